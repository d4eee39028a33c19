"""DERL's variable-terrain corridor as a height grid (0.1 m cells), drawn from a seeded stream.

A corridor runs along +x from its back edge x = -start_flat to x = length - start_flat and spans
y in [-width/2, width/2]. It starts with a flat box of half-length `start_flat` centred on the
spawn point x = 0, then repeats [flat, obstacle] until it reaches its length: a flat of
half-length {1, 2, 3} m that overruns is shortened to fit (and ends the corridor); an obstacle
that overruns is skipped (a later, shorter one may still fit). Obstacles span the full width and
return to the base height, so they must be crossed. The obstacle kinds and their (half-length)
ranges are DERL's:

- hills: one sine hump along x, constant in y, half-length {4, 8} m, height {0.6, 0.7, ... 1.2} m;
- steps: 7 levels 0, .2, .4, .6, .4, .2, 0 m, each tread 1/8 of the segment (the top one 2/8),
  half-length {12, 16} m;
- rubble: y-strips of 10-19 cells, each a triangle wave 0 -> 2 -> 0 along x with f/2 periods
  over the segment (f in {10, 15}) clipped at c in {0.2, 0.3} m, half-length {4, 8} m.

Heights are metres above the base (flat ground is 0). Grid orientation (DERL's rough edge R1
fixed): `heights[r, c]` is the height at x = x_min + 0.1 c, y = y_min + 0.1 r, so row 0 is the
-y edge and column 0 the back edge, exactly MuJoCo's hfield convention; the same array is what
MuJoCo collides with and what the height map reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from darlei.worlds.options import TERRAIN_TYPES

CELL = 0.1
"""Grid spacing (m): DERL's 10 cells per metre."""
FLAT_HALF_LENGTHS = (1, 2, 3)
HILL_HALF_LENGTHS = (4, 8)
HILL_HEIGHTS = tuple(round(0.6 + 0.1 * i, 1) for i in range(7))
STEP_HALF_LENGTHS = (12, 16)
STEP_LEVELS = (0.0, 0.2, 0.4, 0.6, 0.4, 0.2, 0.0)
STEP_TREADS = (1, 1, 1, 2, 1, 1, 1)
"""Tread of each level in eighths of the segment."""
RUBBLE_HALF_LENGTHS = (4, 8)
RUBBLE_STRIP_ROWS = (10, 19)
"""Inclusive range of a rubble strip's width in cells."""
RUBBLE_FREQUENCIES = (10, 15)
RUBBLE_CLIPS = (0.2, 0.3)
_HALF_LENGTHS = {"hills": HILL_HALF_LENGTHS, "steps": STEP_HALF_LENGTHS,
                 "rubble": RUBBLE_HALF_LENGTHS}


@dataclass(frozen=True)
class Segment:
    """One piece of a corridor, in corridor metres from the back edge."""

    kind: str
    """'start', 'flat' or a TERRAIN_TYPES kind."""
    start: float
    end: float


@dataclass(frozen=True)
class Corridor:
    """One terrain instance: its height grid and the segments it was drawn as."""

    heights: np.ndarray
    """(rows, cols) float32 heights above the base (m); rows along +y, columns along +x."""
    segments: tuple[Segment, ...]


def grid_shape(length: float, width: float) -> tuple[int, int]:
    """(rows, cols) of a corridor's grid: one sample every CELL, both edges included."""
    return int(round(width / CELL)) + 1, int(round(length / CELL)) + 1


def _layout(rng: np.random.Generator, length: float, start_flat: float,
            types: tuple[str, ...]) -> list[Segment]:
    segments = [Segment("start", 0.0, 2.0 * start_flat)]
    pos = 2.0 * start_flat
    while pos < length - 1e-9:
        flat = 2.0 * float(rng.choice(FLAT_HALF_LENGTHS))
        end = min(pos + flat, length)
        segments.append(Segment("flat", pos, end))
        pos = end
        if pos >= length - 1e-9 or not types:
            continue
        kind = str(types[int(rng.integers(len(types)))])
        seg = 2.0 * float(rng.choice(_HALF_LENGTHS[kind]))
        if pos + seg <= length + 1e-9:
            segments.append(Segment(kind, pos, pos + seg))
            pos += seg
    return segments


def _hill(u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return float(rng.choice(HILL_HEIGHTS)) * np.sin(np.pi * u)


def _steps(u: np.ndarray) -> np.ndarray:
    edges = np.cumsum(STEP_TREADS) / 8.0
    level = np.minimum(np.searchsorted(edges, u, side="right"), len(STEP_LEVELS) - 1)
    return np.asarray(STEP_LEVELS)[level]


def _rubble(u: np.ndarray, rows: int, rng: np.random.Generator) -> np.ndarray:
    out = np.empty((rows, u.size))
    r = 0
    while r < rows:
        n = int(rng.integers(RUBBLE_STRIP_ROWS[0], RUBBLE_STRIP_ROWS[1] + 1))
        f = float(rng.choice(RUBBLE_FREQUENCIES))
        c = float(rng.choice(RUBBLE_CLIPS))
        phase = np.mod(u * f / 2.0, 1.0)
        wave = 2.0 * (1.0 - np.abs(1.0 - 2.0 * phase))
        out[r:r + n] = np.minimum(wave, c)
        r += n
    return out


def corridor(rng: np.random.Generator, length: float, width: float, start_flat: float,
             types: tuple[str, ...] = TERRAIN_TYPES) -> Corridor:
    """One corridor of `length` x `width` m (full extents) drawn from `rng` (module docstring)."""
    rows, cols = grid_shape(length, width)
    heights = np.zeros((rows, cols))
    x = np.arange(cols) * CELL
    segments = _layout(rng, length, start_flat, types)
    for seg in segments:
        if seg.kind in ("start", "flat"):
            continue
        # samples with start <= x < end (the shared edge sample is the next segment's)
        cs = np.nonzero((x >= seg.start - 1e-9) & (x < seg.end - 1e-9))[0]
        u = (x[cs] - seg.start) / (seg.end - seg.start)
        if seg.kind == "hills":
            heights[:, cs] = _hill(u, rng)[None, :]
        elif seg.kind == "steps":
            heights[:, cs] = _steps(u)[None, :]
        else:
            heights[:, cs] = _rubble(u, rows, rng)
    return Corridor(heights.astype(np.float32), tuple(segments))
