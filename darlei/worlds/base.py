"""The world hooks: what a world adds to the flat ground of the locomotion task.

A world supplies, all batched over envs (no Python loop over envs):

- the model: `add_to(spec, agent)` edits the world spec (geoms, an hfield, free bodies such as a
  box, sites and sensors on the creature) and `after_compile(model)` writes what MuJoCo would
  rescale (hfield samples). A free body adds `object_nq` / `object_nv` coordinates to each
  physics world after the creature's, and sensors `extra_sensors` entries after its sensordata;
  the task views the creature's slice only and hands the world the rest (`Frame`).
- placement at reset: `place(ids, qpos, origins, targets)` moves the start pose of the envs that
  reset (spawn origin, lift above the terrain, a pitch) and returns their objects' start state;
  `start(frame, ids)` sees the state applied (to set a previous distance, a goal index).
- `ground(xy)`: the height of the ground under points (None: the floor plane z = 0).
- `observe(frame, rows)`: the entries after the paper's 12 + 3A + 2F columns, in the order
  height map, goal vector (3), object vector (12); `obs_size` of them.
- `advance(frame)`: after each physics step, before the observation: goals reached move on.
- `reward(frame, terms)`: edits the locomotion task's reward terms in place (DERL's task terms
  replace or join the paper's; one scale for all: docs/worlds.md, "Reward scale").
- `ends(frame)`: (terminated, truncated) (N,) bool beyond the fall test, or None.
- `fall_fraction`: the fall threshold's fraction of the reference height (None: the config's).

`FlatWorld` is the paper's ground: every hook does nothing, so the flat task is bit for bit what
it was before worlds existed. Every other world gives each env its own physics world
(`task.collisions` must be off), so its free bodies and sensors simply follow the creature's.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import torch

PROGRESS_BONUS_METRES = 0.1
"""DERL's success bonus (+10 at its 100 per metre) in metres of progress (docs/worlds.md)."""


@dataclass
class Frame:
    """What a world reads each step: (N, .) float64 tensors of the task (views, not copies)."""

    qpos: torch.Tensor
    """(N, nq) the creature's joint positions (root first)."""
    qvel: torch.Tensor
    """(N, nv) the creature's joint velocities."""
    obj_qpos: torch.Tensor
    """(N, object_nq) the world's free bodies' positions (empty without one)."""
    obj_qvel: torch.Tensor
    """(N, object_nv) their velocities."""
    sensors: torch.Tensor
    """(N, extra_sensors) the sensordata the world added (empty without)."""
    origins: torch.Tensor
    """(N, 2) each env's spawn origin."""
    targets: torch.Tensor
    """(N, 2) each env's target (angle-to-target and heading columns, progress); a world may
    write rows of it in `reward` (a goal reached moves on) when `moves_targets`."""
    progress: torch.Tensor
    """(N,) speed (m/s) towards the target this step (the paper's progress; 0 in `start`)."""
    dt: float
    """Control step (s)."""
    ground: torch.Tensor | None = None
    """(N,) ground height under each torso, as the observation last read it (None: z = 0)."""


class World:
    """The flat ground: the base every world extends (module docstring)."""

    name = "flat"
    obs_size = 0
    object_nq = 0
    object_nv = 0
    extra_sensors = 0
    moves_targets = False
    fall_fraction: float | None = None

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        """Add the world's geoms, bodies, sites and sensors to a one-agent world spec."""

    def after_compile(self, model: mujoco.MjModel) -> None:
        """Write what compiling would alter (hfield samples) into the compiled model."""

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        """Told once by the task: env count, control step, the creature's horizontal reach."""

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Place envs `ids` that reset: edit their start poses `qpos` (n, nq) and the rows `ids`
        of `origins` / `targets` in place; the objects' (qpos (n, object_nq), qvel) or None."""
        return None

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        """Envs `ids` begin an episode in the state of `frame` (after it was applied)."""

    def advance(self, frame: Frame) -> None:
        """After the physics step, before the observation: move the targets of envs whose goal
        was reached (`moves_targets`), remembering what the reward must pay for it."""

    def ground(self, xy: torch.Tensor) -> torch.Tensor | None:
        """(N,) float64 ground height under xy (N, 2); None: the floor plane z = 0."""
        return None

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor | None:
        """(N, obs_size) the world's entries (rows: only these envs moved since the last call,
        None: all); None when obs_size is 0."""
        return None

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        """Edit the reward terms (N,) of this step in place."""

    def ends(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor] | None:
        """(terminated, truncated) (N,) bool beyond the fall test, or None."""
        return None


FlatWorld = World
"""`task.world=flat`: the paper's floor plane and nothing more."""


def torso_frame(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """World vectors v (N, 3) expressed in the frames of quaternions quat (N, 4), w-x-y-z."""
    w, x, y, z = quat.unbind(-1)
    ax = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)
    ay = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)
    az = torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), -1)
    return torch.stack(((ax * v).sum(-1), (ay * v).sum(-1), (az * v).sum(-1)), -1)


def rotate(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Vectors v (N, 3) of the frames quat (N, 4) expressed in the world."""
    w, x, y, z = quat.unbind(-1)
    ax = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)
    ay = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)
    az = torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), -1)
    return ax * v[..., 0:1] + ay * v[..., 1:2] + az * v[..., 2:3]


def heading(quat: torch.Tensor) -> torch.Tensor:
    """(N,) yaw of the x axes of frames quat (N, 4): the direction a torso faces."""
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton products a b of quaternions (..., 4), w-x-y-z."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack((aw * bw - ax * bx - ay * by - az * bz,
                        aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw), -1)


WALL_HALF_THICKNESS, WALL_HEIGHT = 0.5, 2.0
"""DERL's boundary walls: 1 m thick, standing 2 m above the floor."""


def add_walls(spec: mujoco.MjSpec, x: tuple[float, float], half_y: float) -> None:
    """DERL's four boundary walls around x in `x`, y in +-`half_y` (their inner faces, m from
    the env's origin: one agent per world, so the origin is the start point), static boxes on
    the world body named wall/0..3."""
    t, h = WALL_HALF_THICKNESS, WALL_HEIGHT / 2
    x0, x1 = x
    cx, hx = (x0 + x1) / 2, (x1 - x0) / 2 + 2 * t
    boxes = (((x0 - t, 0.0), (t, half_y + 2 * t)), ((x1 + t, 0.0), (t, half_y + 2 * t)),
             ((cx, -half_y - t), (hx, t)), ((cx, half_y + t), (hx, t)))
    for i, ((px, py), (sx, sy)) in enumerate(boxes):
        spec.worldbody.add_geom(name=f"wall/{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=[px, py, h], size=[sx, sy, h], rgba=[0.6, 0.6, 0.65, 1.0])


def draw_uniform(gen: torch.Generator, n: int, low: float, high: float,
                 step: float) -> torch.Tensor:
    """(n,) float64 draws from {low, low + step, ..., high} (DERL's placement grids), uniform."""
    count = int(round((high - low) / step)) + 1
    return low + torch.randint(0, count, (n,), generator=gen).to(torch.float64) * step


def success_bonus(dt: float) -> float:
    """The per-step success bonus: DERL's +10 at its 100 per metre, i.e. 0.1 m of progress,
    paid at the progress term's rate of 1/dt per metre (docs/worlds.md, "Reward scale")."""
    return PROGRESS_BONUS_METRES / dt
