"""The variable-terrain world: T corridors side by side in one hfield, envs spawned on them.

MuJoCo's batched simulators share one compiled model across all worlds, and compiling per
episode (what DERL did: a new XML, terrain and model at every reset) would cost as much as the
episode's physics. So `task.<world>.terrain_instances` corridors (`darlei.worlds.terrain`) are drawn
once, from the terrain seed (the run's, `task.<world>.terrain_seed`), and laid along y in one hfield of
one model: tile i is the corridor i, its spawn point at (0, y_i). An env that resets lands on a
tile drawn uniformly from its own seeded stream by moving its spawn origin there; nothing is
recompiled.

Between two tiles there is one grid cell; the side-edge termination (`edge_margin`, 1 m as
DERL) ends an episode before the torso reaches it, so a creature never walks on its neighbour's
corridor, although its height map may see it. The ground is the higher of the creature's floor
plane (z = 0) and the hfield, whose flat samples lie just below the plane (`terrain_data`), so
flat ground costs what the flat world's does; beyond the hfield the plane goes on. The episode
ends at the side edges and the back edge (terminated) and at the far end (truncated: the walk
succeeded, so the value is bootstrapped).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed
from darlei.worlds.base import Frame, World, heading
from darlei.worlds.heightmap import HeightGrid, HeightMap, map_points
from darlei.worlds.options import VariableConfig
from darlei.worlds.terrain import CELL, Corridor, corridor, grid_shape

HFIELD_NAME = "terrain"
"""Name of the hfield asset and of its geom."""
BASE_DEPTH = 0.5
"""Thickness (m) of the solid below the hfield's lowest sample."""
SINK = 0.02
"""Depth (m) below the floor plane at which the hfield's flat samples lie (`terrain_data`)."""


@dataclass(frozen=True)
class Layout:
    """Where the tiles lie in the world."""

    rows: int
    """Grid rows of one tile (along y)."""
    cols: int
    """Grid columns of the corridor (along x)."""
    pitch: float
    """Distance (m) between the centre lines of neighbouring tiles."""
    x0: float
    """World x of column 0 (the back edge)."""
    y0: float
    """World y of row 0 of tile 0."""

    def centre_y(self, instances: int) -> np.ndarray:
        """(T,) world y of each tile's centre line."""
        half = (self.rows - 1) * CELL / 2.0
        return self.y0 + half + np.arange(instances) * self.pitch


def height_map_size(cfg: VariableConfig) -> int:
    """Entries of the height map `cfg` asks for (0: none), without building it."""
    if cfg.height_map_resolution <= 0:
        return 0
    xs, ys = map_points(cfg.height_map_extent, cfg.height_map_resolution, CELL)
    return len(xs) * len(ys)


@dataclass(frozen=True)
class Dims:
    """The size of the tiles of a world and how many there are."""

    length: float
    """Full length (m) of a tile along +x."""
    width: float
    """Full width (m) of a tile along y."""
    start_flat: float
    """Distance (m) from a tile's back edge to its spawn point."""
    instances: int
    """Tiles side by side."""

    @staticmethod
    def of(cfg: VariableConfig) -> Dims:
        """The corridors `task.<world>.terrain_*` ask for."""
        return Dims(cfg.terrain_length, cfg.terrain_width, cfg.terrain_start_flat,
                    cfg.terrain_instances)


def layout(cfg: VariableConfig | Dims) -> Layout:
    """The tile layout: tiles along y, centred on y = 0, spawn points at x = 0."""
    d = Dims.of(cfg) if isinstance(cfg, VariableConfig) else cfg
    rows, cols = grid_shape(d.length, d.width)
    pitch = (rows + 1) * CELL  # one cell between neighbouring tiles
    total = d.instances * (rows + 1) - 1
    return Layout(rows, cols, pitch, -d.start_flat, -(total - 1) * CELL / 2.0)


DISTINCT_TRIES = 100
"""Redraws of an instance that repeats an earlier one before the repeat is kept."""


def terrain_seed(cfg: VariableConfig, seed: int) -> int:
    """The seed a task's terrain instances are drawn from: `terrain_seed`, or the task's
    own seed where it is -1 (a task built outside a training, RunConfig.training_task)."""
    return cfg.terrain_seed if cfg.terrain_seed >= 0 else seed


def draw_corridors(cfg: VariableConfig, seed: int, draw=None, stream: str = "terrain"
                   ) -> list[Corridor]:
    """The T distinct corridors of a task seed: corridor i from its own stream (seed, 'world',
    `stream`, i, try). Layouts without random heights (flats and steps only) can repeat; such
    a repeat is redrawn from the instance's next stream, so the T instances differ. `draw(gen)`
    replaces DERL's corridor generator (the obstacle task's boxes)."""
    out: list[Corridor] = []
    seen: set[bytes] = set()
    for i in range(cfg.terrain_instances):
        for attempt in range(DISTINCT_TRIES):
            gen = np.random.default_rng(derive_seed(seed, "world", stream, i, attempt))
            c = corridor(gen, cfg.terrain_length, cfg.terrain_width, cfg.terrain_start_flat,
                         cfg.terrain_types) if draw is None else draw(gen)
            if c.heights.tobytes() not in seen:
                break
        seen.add(c.heights.tobytes())
        out.append(c)
    return out


def stack_tiles(corridors: list[Corridor]) -> np.ndarray:
    """One (T x rows + T - 1, cols) grid: the tiles along +y with one cell between each two (that
    cell is the mean of its neighbours, so no wall rises between tiles)."""
    parts: list[np.ndarray] = []
    for i, c in enumerate(corridors):
        if i:
            parts.append(0.5 * (corridors[i - 1].heights[-1:] + c.heights[:1]))
        parts.append(c.heights)
    return np.concatenate(parts).astype(np.float32)


def terrain_data(heights: np.ndarray) -> np.ndarray:
    """The hfield's samples: the heights, with the flat ones (0) sunk SINK below the floor plane.

    The ground is then the higher of the plane and the hfield. Where the terrain is flat the
    plane holds the creature and MuJoCo's hfield test stops at its bounding-box check (a plane
    contact is several times cheaper than the hfield's per-cell convex tests); elsewhere the
    hfield rises above the plane. Within one cell of an obstacle's foot the surface dips at most
    SINK below the drawn heights; the height map reads this very surface (`HeightGrid`)."""
    return np.where(heights > 0.0, heights, -SINK).astype(np.float32)


class VariableWorld(World):
    """The terrain of one task: its hfield, spawn origins, ground heights and height map."""

    name = "variable"

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device,
                 corridors: list[Corridor] | None = None, dims: Dims | None = None) -> None:
        self.cfg = cfg
        self.opts = opts = cfg.world_options
        self.device = device
        self.dims = Dims.of(opts) if dims is None else dims
        self.layout = lay = layout(self.dims)
        self.corridors = draw_corridors(opts, terrain_seed(opts, seed)) if corridors is None \
            else corridors
        self.data = terrain_data(stack_tiles(self.corridors))
        """The hfield's samples (m), tiles stacked along y; the torch grid shares this memory."""
        self.grid = HeightGrid(self.data, lay.x0, lay.y0, CELL, device)
        self.height_map = HeightMap(self.grid, opts.height_map_extent,
                                    opts.height_map_resolution) \
            if opts.height_map_resolution > 0 else None
        centres = lay.centre_y(self.dims.instances)
        self.tile_origins = torch.as_tensor(
            np.stack((np.zeros_like(centres), centres), -1), dtype=torch.float64, device=device)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(derive_seed(seed, "world", "instance"))
        self.map_size = 0 if self.height_map is None else self.height_map.size
        self.obs_size = self.map_size
        self.tiles = torch.zeros(0, dtype=torch.int64, device=device)
        self._reach = 0.0

    @property
    def heights(self) -> np.ndarray:
        """The drawn heights of all tiles, stacked as in the hfield (built on each call)."""
        return stack_tiles(self.corridors)

    # --- the world hooks (darlei/worlds/base.py) ----------------------------------------------

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        self.tiles = torch.zeros(num_envs, dtype=torch.int64, device=device)
        self._hmap = torch.zeros(num_envs, self.map_size, dtype=torch.float64, device=device)
        self._reach = reach

    def after_compile(self, model: mujoco.MjModel) -> None:
        self.write_data(model)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Move resetting envs to a random terrain instance, lifted by the ground under them;
        the target 1000 m along +x of the new origin."""
        tiles, origin = self.draw_origins(ids.numel())
        self.tiles[ids] = tiles
        origins[ids] = origin
        targets[ids] = origin + torch.tensor([self.cfg.target_distance, 0.0],
                                             dtype=origin.dtype, device=origin.device)
        qpos[:, 0:2] += origin
        qpos[:, 2] += self.spawn_lift(qpos[:, 0:2], self._reach)
        return None

    def observe_map(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor:
        """(N, map_size) the height maps, read again for `rows` only (None: all)."""
        if self.height_map is None or frame.ground is None:
            return self._hmap
        r = slice(None) if rows is None else rows
        q = frame.qpos
        self._hmap[r] = self.read_map(q[r, 0:2], heading(q[r, 3:7]), frame.ground[r])
        return self._hmap

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor | None:
        return self.observe_map(frame, rows) if self.map_size else None

    def ends(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor]:
        return self.edges(frame.qpos[:, 0:2], frame.origins)

    # --- the model ----------------------------------------------------------------------------

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel | None = None) -> None:
        """Add the terrain hfield to a world spec (its data is written by `write_data`, after
        compiling); the spec's floor plane stays."""
        rows, cols = self.data.shape
        low, high = float(self.data.min()), float(self.data.max())
        self._low, self._span = low, max(high - low, 1e-3)
        half_x, half_y = (cols - 1) * CELL / 2.0, (rows - 1) * CELL / 2.0
        hf = spec.add_hfield(name=HFIELD_NAME, nrow=rows, ncol=cols,
                             size=[half_x, half_y, self._span, BASE_DEPTH])
        hf.userdata = np.zeros(rows * cols).tolist()
        lay = self.layout
        spec.worldbody.add_geom(name=HFIELD_NAME, type=mujoco.mjtGeom.mjGEOM_HFIELD,
                                hfieldname=HFIELD_NAME,
                                pos=[lay.x0 + half_x, lay.y0 + half_y, low],
                                rgba=[0.55, 0.6, 0.5, 1.0])

    def write_data(self, model: mujoco.MjModel) -> None:
        """Write the heights into the compiled model's hfield (MuJoCo would rescale user data)."""
        h = model.hfield(HFIELD_NAME)
        adr, n = int(h.adr[0]), int(h.nrow[0] * h.ncol[0])
        model.hfield_data[adr:adr + n] = ((self.data - self._low) / self._span).reshape(-1)

    # --- placement and reading ----------------------------------------------------------------

    def draw_origins(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(tile index (n,), spawn origin (n, 2)) of n envs that reset, from the world's stream."""
        tiles = torch.randint(0, self.dims.instances, (n,), generator=self._gen)
        tiles = tiles.to(self.tile_origins.device)
        return tiles, self.tile_origins[tiles]

    def ground(self, xy: torch.Tensor) -> torch.Tensor:
        """(N,) float64 height of the ground MuJoCo collides with under points xy (N, 2)."""
        return self.grid.surface(xy).to(torch.float64)

    def spawn_lift(self, xy: torch.Tensor, reach: float) -> torch.Tensor:
        """(N,) float64 highest ground within `reach` of xy: the body spawns that much higher than
        on flat ground, so it keeps its clearance above the terrain under it."""
        return self.grid.max_over(xy, reach).to(torch.float64).clamp_min(0.0)

    def read_map(self, xy: torch.Tensor, yaw: torch.Tensor,
                 ground: torch.Tensor) -> torch.Tensor:
        """(N, map_size) height map around torsos at xy (N, 2) facing `yaw` (N,)."""
        if self.height_map is None:
            return xy.new_zeros(xy.shape[0], 0)
        return self.height_map.read(xy, yaw, ground.to(torch.float32)).to(xy.dtype)

    def edges(self, xy: torch.Tensor, origin: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(terminated, truncated) (N,) bool: the torso at a side or the back edge (within
        `edge_margin`), or at the far end of its corridor."""
        d, margin = self.dims, self.opts.edge_margin
        rel = xy - origin
        side = rel[:, 1].abs() >= d.width / 2.0 - margin
        back = rel[:, 0] <= -d.start_flat + margin
        far = rel[:, 0] >= d.length - d.start_flat - margin
        return side | back, far & ~(side | back)


def horizontal_reach(model: mujoco.MjModel) -> float:
    """Largest horizontal distance (m) from the root body to any point of the creature's geoms in
    its start pose (root as in the MJCF, joints at 0): the footprint a spawn must clear."""
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[1:]] = 0.0
    mujoco.mj_forward(model, data)
    geoms = np.nonzero(model.geom_bodyid != 0)[0]
    if geoms.size == 0:
        return 0.0
    root = int(model.body_rootid[model.geom_bodyid[geoms[0]]])
    d = np.linalg.norm(data.geom_xpos[geoms, :2] - data.xpos[root, :2], axis=1)
    return float((d + model.geom_rbound[geoms]).max())
