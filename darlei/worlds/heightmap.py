"""Batched reads of a height grid: the surface MuJoCo collides with, and DERL's height map.

`HeightGrid.surface(xy)` is the height of the ground MuJoCo collides with at any points: the
higher of the floor plane (z = 0) and the hfield. MuJoCo splits each hfield cell into two
triangles along the diagonal from (c, r) to (c + 1, r + 1) and collides with those planes, so
the hfield's surface is that piecewise-linear interpolation of its samples (checked against
`mujoco.mj_ray` in tests/test_worlds_heightmap.py). Outside the grid the plane alone is the
ground.

The height map (DERL's HfieldObs2D) samples a non-uniform grid around the torso, dense near it:
for a side of E cells the offsets are the distinct int(E q_i / q_max), q_i = -ln(1 - i / K),
i = 0 .. K-1, with K = E (DERL's grid: 30 x 47 = 1410 points for 1 m behind, 4 m ahead and 4 m to
each side) or fewer points per side (`resolution` = K / E < 1). The grid turns with the torso's
heading (its x axis in the xy plane) and each value is the surface height there minus the height
under the torso. Points are in the torso's frame, x (behind to ahead) outer, y (right, -y, to
left) inner: entry ix * ny + iy.
"""

from __future__ import annotations

import math

import numpy as np
import torch

FLOOR = 0.0
"""Height (m) of the floor plane, the ground wherever the hfield lies below it or ends."""


def side_offsets(cells: int, resolution: float = 1.0) -> np.ndarray:
    """Distinct offsets (in cells, 0 first, `cells` last) of one side of the height-map grid."""
    if cells <= 0:
        return np.zeros(1, dtype=np.int64)
    k = max(2, int(round(resolution * cells)))
    i = np.arange(k)
    q = -np.log(1.0 - i / k)
    return np.unique((cells * q / q.max()).astype(np.int64))


def map_points(extent: tuple[float, float, float, float], resolution: float,
               cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(x offsets, y offsets) in metres for extents (behind, ahead, right, left)."""
    behind, ahead, right, left = (int(round(e / cell)) for e in extent)
    xs = np.concatenate((-side_offsets(behind, resolution)[:0:-1], side_offsets(ahead, resolution)))
    ys = np.concatenate((-side_offsets(right, resolution)[:0:-1], side_offsets(left, resolution)))
    return xs * cell, ys * cell


class HeightGrid:
    """A height grid laid in the world: sample (r, c) at (x0 + c cell, y0 + r cell)."""

    def __init__(self, heights: np.ndarray, x0: float, y0: float, cell: float,
                 device: torch.device) -> None:
        self.rows, self.cols = heights.shape
        self.x0, self.y0, self.cell = float(x0), float(y0), float(cell)
        self.heights = torch.as_tensor(heights, dtype=torch.float32, device=device).reshape(-1)

    def surface(self, xy: torch.Tensor) -> torch.Tensor:
        """Heights (...,) float32 of the ground at points xy (..., 2)."""
        return self.surface_uv((xy[..., 0] - self.x0) / self.cell,
                               (xy[..., 1] - self.y0) / self.cell)

    def surface_uv(self, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """`surface` at grid coordinates (u: columns, v: rows; any float dtype)."""
        inside = (u >= 0) & (u <= self.cols - 1) & (v >= 0) & (v <= self.rows - 1)
        c = torch.floor(u).clamp_(0, self.cols - 2)
        r = torch.floor(v).clamp_(0, self.rows - 2)
        fu = (u - c).clamp_(0.0, 1.0).to(torch.float32)
        fv = (v - r).clamp_(0.0, 1.0).to(torch.float32)
        i00 = (r.to(torch.int64) * self.cols).add_(c.to(torch.int64))
        # MuJoCo's two triangles per cell, split along the (0, 0)-(1, 1) diagonal: the third
        # corner of the one holding the point is (1, 0) when fu >= fv, else (0, 1)
        step = torch.where(fu >= fv, 1, self.cols)
        h00, corner, h11 = (self._take(i) for i in (i00, i00 + step, i00 + (self.cols + 1)))
        a, b = torch.maximum(fu, fv), torch.minimum(fu, fv)
        z = h00 + a * (corner - h00) + b * (h11 - corner)
        return torch.where(inside, z.clamp_min_(FLOOR), FLOOR)

    def _take(self, index: torch.Tensor) -> torch.Tensor:
        """heights[index] for an index tensor of any shape (index_select: the fastest gather)."""
        return self.heights.index_select(0, index.reshape(-1)).view(index.shape)

    def max_over(self, xy: torch.Tensor, radius: float) -> torch.Tensor:
        """(N,) highest surface within a square of half-side `radius` around points xy (N, 2),
        sampled every cell: the ground a body of that reach could touch there."""
        n = int(math.ceil(radius / self.cell))
        d = torch.arange(-n, n + 1, device=xy.device, dtype=xy.dtype) * self.cell
        grid = torch.stack(torch.meshgrid(d, d, indexing="ij"), -1).reshape(-1, 2)
        return self.surface(xy.unsqueeze(1) + grid).amax(1)


class HeightMap:
    """The heading-aligned height map of `HeightGrid` around N torsos (module docstring)."""

    def __init__(self, grid: HeightGrid, extent: tuple[float, float, float, float],
                 resolution: float) -> None:
        self.grid = grid
        xs, ys = map_points(extent, resolution, grid.cell)
        self.shape = (len(xs), len(ys))
        px, py = np.meshgrid(xs, ys, indexing="ij")
        pts = np.stack((px.reshape(-1), py.reshape(-1)), -1)
        self.points = torch.as_tensor(pts, dtype=torch.float64, device=grid.heights.device)
        """(size, 2) sample points in the torso's frame (m)."""
        self._cells = (self.points / grid.cell).to(torch.float32).T.contiguous()

    @property
    def size(self) -> int:
        """Entries of one map."""
        return self.shape[0] * self.shape[1]

    def read(self, xy: torch.Tensor, heading: torch.Tensor, ground: torch.Tensor) -> torch.Tensor:
        """(N, size) heights relative to `ground` (N,) of the grid turned by `heading` (N,) rad
        around torso positions xy (N, 2)."""
        g = self.grid
        # the torso in grid coordinates in float64 (the grid spans hundreds of metres), the
        # offsets around it (at most a few metres) in float32
        u0 = ((xy[:, 0] - g.x0) / g.cell).to(torch.float32).unsqueeze(-1)
        v0 = ((xy[:, 1] - g.y0) / g.cell).to(torch.float32).unsqueeze(-1)
        cos = torch.cos(heading).to(torch.float32).unsqueeze(-1)
        sin = torch.sin(heading).to(torch.float32).unsqueeze(-1)
        px, py = self._cells[0], self._cells[1]
        u = torch.addcmul(u0, cos, px).sub_(sin * py)
        v = torch.addcmul(v0, sin, px).add_(cos * py)
        return g.surface_uv(u, v).sub_(ground.to(torch.float32).unsqueeze(-1))
