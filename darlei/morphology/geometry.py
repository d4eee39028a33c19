"""Exact geometry of a genome in its zero pose, without a physics engine (Q10, docs/morphology.md).

All body frames are parallel to the torso frame, so a body's world position is the sum of the
offsets down its chain. Unit vectors are built so that a mirrored direction is *exactly* the
first one with y negated (Q2/Q3): θ > 180° is computed as the reflection of 360° - θ. Nothing is
rounded to 2 decimals as upstream did; components are only cleaned of float noise (1e-12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from darlei.morphology.genome import Genome, Limb

Vec = tuple[float, float, float]


def _clean(x: float) -> float:
    return round(x, 12) + 0.0  # +0.0 turns -0.0 into 0.0


def unit(theta: int, phi: int) -> Vec:
    """u(θ, φ) = (sin φ cos θ, sin φ sin θ, cos φ), mirror-exact."""
    if phi == 180:
        return (0.0, 0.0, -1.0)
    if theta % 360 > 180:
        x, y, z = unit((360 - theta) % 360, phi)
        return (x, -y + 0.0, z)
    t, p = math.radians(theta), math.radians(phi)
    return (_clean(math.sin(p) * math.cos(t)), _clean(math.sin(p) * math.sin(t)),
            _clean(math.cos(p)))


def scale(k: float, v: Vec) -> Vec:
    return (k * v[0], k * v[1], k * v[2])


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@dataclass(frozen=True)
class LimbFrame:
    """Where one limb sits in its parent's frame and in the torso frame (zero pose)."""

    limb: Limb
    u: Vec
    """Unit direction of the limb."""
    local_pos: Vec
    """Body position in the parent body's frame (the MJCF `pos`)."""
    origin: Vec
    """Body origin in the torso frame (= start of the capsule segment)."""
    tip: Vec
    """End of the capsule segment in the torso frame (the capsule extends r beyond it)."""


def site_offset(genome: Genome, parent: LimbFrame | None, site: str) -> Vec:
    """Position of an attachment site in its owner's frame."""
    if site == "torso":
        return (0.0, 0.0, 0.0)
    assert parent is not None
    r, h = genome.limb_radius, parent.limb.length
    return scale(r + h / 2 if site == "mid" else r + h, parent.u)


def frames(genome: Genome) -> dict[int, LimbFrame]:
    """Every limb's frame; limbs are in id order, so parents are placed before children."""
    out: dict[int, LimbFrame] = {}
    r = genome.limb_radius
    for limb in genome.limbs:
        parent = None if limb.parent is None else out[limb.parent]
        u = unit(*limb.direction)
        rho = genome.torso_radius if parent is None else r
        local = add(site_offset(genome, parent, limb.site), scale(rho, u))
        origin = local if parent is None else add(parent.origin, local)
        out[limb.id] = LimbFrame(limb, u, local, origin, add(origin, scale(r + limb.length, u)))
    return out


def lowest_z(genome: Genome) -> float:
    """Lowest point of the body relative to the torso centre (capsule surfaces, not sites)."""
    r = genome.limb_radius
    zs = [-genome.torso_radius]
    zs += [min(f.origin[2], f.tip[2]) - r for f in frames(genome).values()]
    return min(zs)


def center_of_mass(genome: Genome) -> np.ndarray:
    """Mass-weighted centre of the torso sphere and the capsules (torso frame)."""
    r = genome.limb_radius
    mass = genome.torso_density * 4.0 / 3.0 * math.pi * genome.torso_radius ** 3
    total, moment = mass, np.zeros(3)
    for f in frames(genome).values():
        seg = r + f.limb.length
        m = genome.limb_density * (math.pi * r * r * seg + 4.0 / 3.0 * math.pi * r ** 3)
        total += m
        moment += m * (np.array(f.origin) + np.array(f.tip)) / 2.0
    return moment / total


def _rotation_to(v: np.ndarray) -> np.ndarray:
    """The minimal rotation taking +z onto unit vector v (MuJoCo's frame for a fromto capsule)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, v))
    if c > 1.0 - 1e-12:
        return np.eye(3)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])  # half turn about x
    a = np.cross(z, v)
    a /= np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s = math.sqrt(max(0.0, 1.0 - c * c))
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def hinge_axis(genome: Genome, limb: Limb, axis: str) -> Vec:
    """World axis of a limb's 'x' or 'y' hinge, mirror-consistent for twins (Q11).

    The capsule frame's z axis points along -u; x and y are the images of the world x and y
    under the minimal rotation z -> -u. For a twin (the higher id of a pair) the x axis is
    negated, so that with equal controls and ranges both twins move as mirror images.
    """
    u = np.array(unit(*limb.direction))
    rot = _rotation_to(-u)
    vec = rot[:, 0] if axis == "x" else rot[:, 1]
    if axis == "x" and limb.twin is not None and limb.id > limb.twin:
        vec = -vec
    return (_clean(float(vec[0])), _clean(float(vec[1])), _clean(float(vec[2])))


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> float:
    """Shortest distance between segments p1q1 and p2q2 (Ericson, Real-Time Collision Detection)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-15
    if a <= eps and e <= eps:
        return float(np.linalg.norm(r))
    if a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return float(np.linalg.norm((p1 + s * d1) - (p2 + t * d2)))


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = min(max(float((p - a) @ d) / float(d @ d), 0.0), 1.0) if float(d @ d) > 0 else 0.0
    return float(np.linalg.norm(p - (a + t * d)))


def allowed_overlap(genome: Genome, a: int | None, b: int) -> bool:
    """Twins hanging from the same site may overlap (they share a pivot region); nothing else.

    The pairs of `overlapping_pairs` this accepts are the ones validation lets through and the
    MJCF excludes from contact.
    """
    if a is None:
        return False
    la, lb = genome.limb(a), genome.limb(b)
    return la.twin == b and la.parent == lb.parent


def overlapping_pairs(genome: Genome) -> list[tuple[int | None, int]]:
    """Pairs of geoms (None = torso, else limb id) whose surfaces overlap in the zero pose.

    Parent-child pairs always overlap by construction (the child body starts inside its parent)
    and are left out; every other pair that overlaps or touches (as MuJoCo, which reports a
    contact at distance <= 0, would see it) is listed.
    """
    fr = frames(genome)
    r, big_r = genome.limb_radius, genome.torso_radius
    seg = {k: (np.array(f.origin), np.array(f.tip)) for k, f in fr.items()}
    out: list[tuple[int | None, int]] = []
    tol = -1e-7  # touching counts, up to float noise
    ids = sorted(fr)
    for i in ids:
        if fr[i].limb.parent is not None and \
                point_segment_distance(np.zeros(3), *seg[i]) < big_r + r - tol:
            out.append((None, i))
    for n, i in enumerate(ids):
        for j in ids[n + 1:]:
            if fr[j].limb.parent == i or fr[i].limb.parent == j:
                continue
            if segment_distance(*seg[i], *seg[j]) < 2 * r - tol:
                out.append((i, j))
    return out
