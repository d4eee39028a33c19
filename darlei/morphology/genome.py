"""The UNIMAL genome as plain data: a sphere torso and a tree of capsule limbs (docs/morphology.md).

The genome is the single source of truth; the MJCF is derived from it (mjcf.py) and never parsed
back. Limb ids are stable: a limb keeps its id through every mutation and ids are never reused
after a deletion (`next_limb_id` only grows). Directions are integer degrees on the sampler's
45° grid (θ azimuth from +x towards +y, φ polar angle from +z); a mirror pair is two limbs that
name each other as `twin`. `from_json` checks everything that can be checked without a
configuration: types, unknown keys, physically sane numbers (SIZE_RANGE, DENSITY_RANGE,
GEAR_RANGE), the tree, the limb-count limit and bilateral symmetry. No MuJoCo here.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

from darlei.errors import GenomeError, one_line

FORMAT = "darlei.unimal/1"
"""Value of the "format" key of every genome JSON file."""
MAX_LIMBS = 10
"""Hard limit on limbs that `from_json` enforces (MorphologyConfig.max_limbs may be lower)."""
SITES = ("torso", "mid", "end")
"""Where a limb hangs: the torso centre, or the midpoint or end point of its parent limb."""
AXES = ("x", "y")
"""Hinge axes: the x or y axis of the limb's capsule frame (both perpendicular to the limb)."""
SIZE_RANGE = (0.01, 10.0)
"""Lengths and radii (m) a genome may hold: far outside, MuJoCo cannot compile or simulate it."""
DENSITY_RANGE = (10.0, 1e5)
"""Densities (kg/m^3) a genome may hold (the config's are 500-1000; osmium is 22,590)."""
GEAR_RANGE = (0.0, 1e4)
"""Motor gears a genome may hold: positive, at most this (the config's are 150-300)."""
MAX_LIMB_ID = 10**6
"""Largest limb id (and next_limb_id): a million mutations is more than any run makes."""
_ID_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def check_id(value: object, what: str = "genome id") -> str:
    """A genome id doubles as a file name, so it is restricted to a safe alphabet."""
    if not isinstance(value, str) or not _ID_RE.match(value):
        raise GenomeError(f"{what} {value!r} must be 1-64 characters of letters, digits, '_', '.', '-'")
    return value


def canonical_direction(theta: int, phi: int) -> tuple[int, int]:
    """Straight down (φ = 180°) is one direction whatever θ says; store it as θ = 0."""
    return (0, 180) if phi == 180 else (theta % 360, phi)


def mirrored_direction(theta: int, phi: int) -> tuple[int, int]:
    """The direction reflected in the xz plane (y -> -y): θ -> 360° - θ."""
    return canonical_direction((360 - theta) % 360, phi)


@dataclass(frozen=True)
class Hinge:
    """One hinge joint of a limb."""

    axis: str
    """'x' or 'y': which axis of the limb's capsule frame the hinge turns about."""
    range: tuple[int, int]
    """(low, high) joint limits in degrees."""
    gear: float
    """Motor gear: torque = gear x control, control in [-1, 1]."""


@dataclass(frozen=True)
class Limb:
    """One capsule limb and the joint(s) that connect it to its parent."""

    id: int
    """Stable limb id (body name 'limb/<id>')."""
    parent: int | None
    """Id of the parent limb, or None when the limb hangs from the torso."""
    site: str
    """'torso', 'mid' or 'end': the attachment point on the parent."""
    theta: int
    """Azimuth of the limb direction in degrees, [0, 360)."""
    phi: int
    """Polar angle of the limb direction from +z in degrees, [90, 180]."""
    length: float
    """Length h of the capsule's cylinder part (m)."""
    hinges: tuple[Hinge, ...]
    """One or two hinges ('x' and/or 'y', in that order)."""
    twin: int | None = None
    """Id of the mirror twin, or None for a limb that lies in the symmetry plane."""

    @property
    def direction(self) -> tuple[int, int]:
        return canonical_direction(self.theta, self.phi)


@dataclass(frozen=True)
class Genome:
    """A whole creature: torso, limb tree, densities, and where it came from."""

    id: str
    """Unique name of the creature (file name of its JSON and MJCF)."""
    parent_id: str | None
    """Id of the genome it was mutated from (None when sampled)."""
    mutation: str | None
    """Name of the mutation operator that made it (None when sampled)."""
    torso_radius: float
    """Radius of the sphere torso (m)."""
    torso_density: float
    """Density of the torso (kg/m^3)."""
    limb_radius: float
    """Radius of every capsule limb (m)."""
    limb_density: float
    """Density shared by all limbs (kg/m^3)."""
    limbs: tuple[Limb, ...] = ()
    """The limbs, ordered by id (so parents come before their children)."""
    next_limb_id: int = 0
    """Id the next grown limb gets; ids are never reused."""
    _by_id: dict[int, Limb] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_id", {limb.id: limb for limb in self.limbs})

    @property
    def num_limbs(self) -> int:
        return len(self.limbs)

    @property
    def num_joints(self) -> int:
        return sum(len(limb.hinges) for limb in self.limbs)

    def limb(self, limb_id: int) -> Limb:
        return self._by_id[limb_id]

    def children(self, parent: int | None) -> tuple[Limb, ...]:
        """Limbs attached to `parent` (None: the torso), in id order."""
        return tuple(limb for limb in self.limbs if limb.parent == parent)

    def leaves(self) -> tuple[Limb, ...]:
        """Limbs without children: the creature's feet."""
        parents = {limb.parent for limb in self.limbs}
        return tuple(limb for limb in self.limbs if limb.id not in parents)

    def groups(self) -> tuple[tuple[int, ...], ...]:
        """Limb groups as grown: (id,) for an in-plane limb, (id, twin) for a mirror pair."""
        return tuple((limb.id,) if limb.twin is None else (limb.id, limb.twin)
                     for limb in self.limbs if limb.twin is None or limb.id < limb.twin)

    def with_limbs(self, limbs: list[Limb] | tuple[Limb, ...], **fields: Any) -> Genome:
        """A copy with the given limbs (sorted by id) and other fields replaced."""
        return replace(self, limbs=tuple(sorted(limbs, key=lambda limb: limb.id)), **fields)

    def with_id(self, id: str, parent_id: str | None = None,
                mutation: str | None = None) -> Genome:
        return replace(self, id=check_id(id), parent_id=parent_id, mutation=mutation)

    def body_equal(self, other: Genome) -> bool:
        """Same creature, ignoring id, parent id and mutation."""
        return (self.torso_radius, self.torso_density, self.limb_radius, self.limb_density,
                self.limbs) == (other.torso_radius, other.torso_density, other.limb_radius,
                                other.limb_density, other.limbs)

    # --- JSON ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT, "id": self.id, "parent_id": self.parent_id,
            "mutation": self.mutation, "torso_radius": self.torso_radius,
            "torso_density": self.torso_density, "limb_radius": self.limb_radius,
            "limb_density": self.limb_density, "next_limb_id": self.next_limb_id,
            "limbs": [{
                "id": limb.id, "parent": limb.parent, "site": limb.site, "theta": limb.theta,
                "phi": limb.phi, "length": limb.length, "twin": limb.twin,
                "joints": [{"axis": h.axis, "range": list(h.range), "gear": h.gear}
                           for h in limb.hinges],
            } for limb in self.limbs],
        }

    def to_json(self) -> str:
        """Deterministic text: fixed key order, two-space indent, trailing newline."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Genome:
        """Parse and check a genome; GenomeError (one line, naming the field) for anything else.

        Python's JSON parser recurses once per nesting level and reads integers of any length,
        so deep nesting and absurd numbers are refused here, before they reach it as a
        RecursionError or a ValueError.
        """
        if isinstance(text, (bytes, bytearray)):
            try:
                text = text.decode("utf-8")
            except UnicodeDecodeError as e:
                raise GenomeError(f"genome is not UTF-8 text: {e}") from None
        if not isinstance(text, str):
            raise GenomeError(f"genome must be JSON text, got {type(text).__name__}")
        depth = _nesting(text)
        if depth > MAX_NESTING:
            raise GenomeError(f"genome JSON is nested {depth} levels deep; at most {MAX_NESTING} "
                              "are accepted (a genome has 5)")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise GenomeError(f"genome is not valid JSON: {e}") from None
        except (ValueError, RecursionError) as e:  # e.g. an integer of more than 4300 digits
            raise GenomeError(f"genome JSON cannot be read: {one_line(e)}") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: Any) -> Genome:
        genome = _parse(data)
        check_tree(genome)
        check_symmetry(genome)
        return genome


# --- parsing ----------------------------------------------------------------------------------

MAX_NESTING = 16
"""Deepest bracket nesting accepted in genome JSON (a genome uses 5: genome, limbs, a limb, its
joints, a joint's range)."""


def _nesting(text: str) -> int:
    """The deepest nesting of [ and { outside JSON strings (a linear scan, no recursion)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest

_GENOME_KEYS = {"format", "id", "parent_id", "mutation", "torso_radius", "torso_density",
                "limb_radius", "limb_density", "next_limb_id", "limbs"}
_LIMB_KEYS = {"id", "parent", "site", "theta", "phi", "length", "twin", "joints"}
_JOINT_KEYS = {"axis", "range", "gear"}


def _keys(obj: Any, allowed: set[str], where: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise GenomeError(f"{where} must be a JSON object, got {type(obj).__name__}")
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise GenomeError(f"{where} has unknown key {unknown[0]!r}")
    missing = sorted(allowed - set(obj))
    if missing:
        raise GenomeError(f"{where} lacks key {missing[0]!r}")
    return obj


def _show(value: Any) -> str:
    """A value for an error message, cut short (a hostile file may hold huge ones)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
    return text if len(text) <= 60 else text[:57] + "..."


def _int(value: Any, where: str, low: int = 0, high: int = MAX_LIMB_ID) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise GenomeError(f"{where} must be an integer, got {_show(value)}")
    if not low <= value <= high:
        raise GenomeError(f"{where} = {_show(value)} is outside [{low}, {high}]")
    return value


def _pos(value: Any, where: str, bounds: tuple[float, float]) -> float:
    """A finite number in (low, high] when low is 0, else in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
            or (isinstance(value, float) and not math.isfinite(value)):
        raise GenomeError(f"{where} must be a positive finite number, got {_show(value)}")
    low, high = bounds
    if value < low or value > high:
        raise GenomeError(f"{where} = {_show(value)} is outside [{low:g}, {high:g}]")
    return float(value)


def _opt_str(value: Any, where: str) -> str | None:
    if value is not None and not isinstance(value, str):
        raise GenomeError(f"{where} must be a string or null, got {value!r}")
    return value


def _parse_hinge(obj: Any, where: str) -> Hinge:
    obj = _keys(obj, _JOINT_KEYS, where)
    if obj["axis"] not in AXES:
        raise GenomeError(f"{where}.axis must be 'x' or 'y', got {obj['axis']!r}")
    rng = obj["range"]
    if not isinstance(rng, list) or len(rng) != 2:
        raise GenomeError(f"{where}.range must be a list [low, high], got {rng!r}")
    low, high = (_int(v, f"{where}.range", -180, 180) for v in rng)
    if low >= high:
        raise GenomeError(f"{where}.range [{low}, {high}] must have low < high")
    return Hinge(obj["axis"], (low, high), _pos(obj["gear"], f"{where}.gear", GEAR_RANGE))


def _parse_limb(obj: Any, where: str) -> Limb:
    obj = _keys(obj, _LIMB_KEYS, where)
    limb_id = _int(obj["id"], f"{where}.id")
    parent = None if obj["parent"] is None else _int(obj["parent"], f"{where}.parent")
    twin = None if obj["twin"] is None else _int(obj["twin"], f"{where}.twin")
    site = obj["site"]
    if site not in SITES:
        raise GenomeError(f"{where}.site must be one of {', '.join(SITES)}, got {site!r}")
    if (site == "torso") != (parent is None):
        raise GenomeError(f"{where}: site 'torso' goes with parent null and only with it")
    joints = obj["joints"]
    if not isinstance(joints, list) or not 1 <= len(joints) <= 2:
        raise GenomeError(f"{where}.joints must be a list of 1 or 2 hinges")
    hinges = tuple(_parse_hinge(j, f"{where}.joints[{k}]") for k, j in enumerate(joints))
    if [h.axis for h in hinges] not in (["x"], ["y"], ["x", "y"]):
        raise GenomeError(f"{where}.joints axes must be x, y or x then y")
    return Limb(limb_id, parent, site, _int(obj["theta"], f"{where}.theta", 0, 359),
                _int(obj["phi"], f"{where}.phi", 90, 180),
                _pos(obj["length"], f"{where}.length", SIZE_RANGE), hinges, twin)


def _parse(data: Any) -> Genome:
    data = _keys(data, _GENOME_KEYS, "genome")
    if data["format"] != FORMAT:
        raise GenomeError(f"genome format must be {FORMAT!r}, got {data['format']!r}")
    limbs_raw = data["limbs"]
    if not isinstance(limbs_raw, list):
        raise GenomeError("genome.limbs must be a list")
    if len(limbs_raw) > MAX_LIMBS:
        raise GenomeError(f"genome has {len(limbs_raw)} limbs, more than the limit {MAX_LIMBS}")
    limbs = [_parse_limb(obj, f"limbs[{k}]") for k, obj in enumerate(limbs_raw)]
    ids = [limb.id for limb in limbs]
    if len(set(ids)) != len(ids):
        raise GenomeError(f"limb ids are not unique: {ids}")
    if ids != sorted(ids):
        raise GenomeError(f"limbs must be listed in increasing id order, got {ids}")
    next_id = _int(data["next_limb_id"], "genome.next_limb_id")
    if ids and next_id <= ids[-1]:
        raise GenomeError(f"next_limb_id {next_id} must exceed every limb id (max {ids[-1]})")
    return Genome(
        id=check_id(data["id"]), parent_id=_opt_str(data["parent_id"], "genome.parent_id"),
        mutation=_opt_str(data["mutation"], "genome.mutation"),
        torso_radius=_pos(data["torso_radius"], "genome.torso_radius", SIZE_RANGE),
        torso_density=_pos(data["torso_density"], "genome.torso_density", DENSITY_RANGE),
        limb_radius=_pos(data["limb_radius"], "genome.limb_radius", SIZE_RANGE),
        limb_density=_pos(data["limb_density"], "genome.limb_density", DENSITY_RANGE),
        limbs=tuple(limbs), next_limb_id=next_id)


# --- structural rules (no geometry) -------------------------------------------------------------

def check_tree(genome: Genome) -> None:
    """Every parent exists, the parent links form no cycle, and the limb count is in bounds."""
    if genome.num_limbs > MAX_LIMBS:
        raise GenomeError(f"genome {genome.id} has {genome.num_limbs} limbs (limit {MAX_LIMBS})")
    by_id = {limb.id: limb for limb in genome.limbs}
    for limb in genome.limbs:
        if limb.parent is not None and limb.parent not in by_id:
            raise GenomeError(f"limb {limb.id}'s parent {limb.parent} does not exist")
    for limb in genome.limbs:
        seen = {limb.id}
        node = limb
        while node.parent is not None:
            if node.parent in seen:
                raise GenomeError(f"limb {limb.id}'s parent chain has a cycle through limb "
                                  f"{node.parent}")
            seen.add(node.parent)
            node = by_id[node.parent]


def _mirror(genome: Genome, limb_id: int | None) -> int | None:
    if limb_id is None:
        return None
    twin = genome.limb(limb_id).twin
    return limb_id if twin is None else twin


def check_symmetry(genome: Genome) -> None:
    """Bilateral symmetry about the xz plane, exactly, from the tree alone.

    The reflection maps each limb to its twin (or to itself when it has none). The body is
    symmetric iff that map is an involution that preserves parents, attachment sites, lengths
    and joints, and maps each limb's direction to the reflected direction. Geometry is then
    symmetric by construction (geometry.py builds mirrored vectors by negating y).
    """
    by_id = {limb.id: limb for limb in genome.limbs}
    for limb in genome.limbs:
        if limb.twin is None:
            if mirrored_direction(*limb.direction) != limb.direction:
                raise GenomeError(f"limb {limb.id} has no twin but direction "
                                  f"(θ={limb.theta}, φ={limb.phi}) leaves the symmetry plane")
            if _mirror(genome, limb.parent) != limb.parent:
                raise GenomeError(f"limb {limb.id} has no twin but hangs from mirrored limb "
                                  f"{limb.parent}")
            continue
        twin = by_id.get(limb.twin)
        if twin is None or twin.id == limb.id or twin.twin != limb.id:
            raise GenomeError(f"limb {limb.id}'s twin {limb.twin} does not name it back")
        if (_mirror(genome, limb.parent) != twin.parent or limb.site != twin.site
                or limb.length != twin.length or limb.hinges != twin.hinges):
            raise GenomeError(f"limbs {limb.id} and {twin.id} are not mirror images "
                              "(parent, site, length or joints differ)")
        if mirrored_direction(*limb.direction) != twin.direction:
            raise GenomeError(f"limbs {limb.id} and {twin.id} directions are not mirrored")
        if limb.parent == twin.parent and limb.direction == twin.direction:
            raise GenomeError(f"twins {limb.id} and {twin.id} coincide")


def canonical_form(genome: Genome, *, full: bool = False) -> str:
    """A string equal for two genomes iff their limb trees are isomorphic with equal parameters.

    Children are sorted by their own canonical strings, so limb ids and growth order do not
    matter. The default compares the body (attachment site, direction, length, joint axes, radii);
    `full=True` adds joint ranges, gears and densities.
    """
    def sub(limb: Limb) -> str:
        theta, phi = limb.direction
        joints = "".join(h.axis + (f"{h.range[0]},{h.range[1]},{h.gear!r}" if full else "")
                         for h in limb.hinges)
        kids = sorted(sub(child) for child in genome.children(limb.id))
        return f"{limb.site}:{theta},{phi}:{limb.length!r}:{joints}[{';'.join(kids)}]"

    head = f"T{genome.torso_radius!r},{genome.limb_radius!r}"
    if full:
        head += f",{genome.torso_density!r},{genome.limb_density!r}"
    return head + "[" + ";".join(sorted(sub(c) for c in genome.children(None))) + "]"
