"""World layout: env radius (spacing) and whether agents of neighbouring envs can collide.

With collisions off every env is its own world holding one agent, so agents never meet. With
collisions on, blocks of g x g neighbouring envs share one compiled world: g^2 copies of the
creature at grid offsets 2 x radius apart, each with its own free joint, motors, sensors, reset
and target, so they can bump into each other. Agents at the edge of a block do not see the
agents of the next block (another world): the arena is a set of g x g patches, not one
unbounded field. g = 4 (16 agents per world) when the env count allows, else 2, else 1: the 4 inner
agents of a 4 x 4 block have all 8 neighbours, edge agents 3 or 5, while there stay many worlds
for the thread pool (256 for 4096 envs), the cost of a world stays linear in its agents, and a
blow-up stays local to 16 agents (an unstable world resets all its agents).

In any world but the flat one (`task.world`, darlei/worlds) every env is its own physics world,
and the world adds to the creature's spec what it needs (an hfield, static boxes, a tilted
floor, a free box or ball after the creature, sites and sensors), docs/worlds.md.

Every copy has the same size, and MuJoCo numbers joints, actuators and sensors in tree order,
so agent k of a world owns the k-th equal slice of qpos, qvel, ctrl and sensordata: the task
views (worlds, K x n) arrays as (envs, n) without copying.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from darlei.errors import ConfigError, ModelError
from darlei.faults import reraise_machine
from darlei.tasks.body import Body
from darlei.worlds.base import World

BLOCK_SIDES = (4, 2, 1)
"""Candidate g (agents per world = g^2) with collisions on, largest first."""


@dataclass(frozen=True)
class Arena:
    """The compiled world and how envs map onto it."""

    model: mujoco.MjModel
    """The world model: agents_per_world copies of the creature plus one floor."""
    agent_model: mujoco.MjModel
    """The one-agent model (per-agent sizes, names, ranges)."""
    num_worlds: int
    """Physics worlds; env e lives in world e // agents_per_world."""
    agents_per_world: int
    """K: agents (envs) per world."""
    origins: np.ndarray
    """(K, 2) xy origin of each agent slot in its world; env e uses slot e % K."""
    spec: mujoco.MjSpec | None = None
    """The spec `model` was compiled from when a world added to it (pictures draw it)."""


def agents_per_world(num_envs: int, collisions: bool) -> int:
    """K for an env count: 1 without collisions, else the largest g^2 in BLOCK_SIDES dividing it."""
    if not collisions:
        return 1
    for g in BLOCK_SIDES:
        if num_envs % (g * g) == 0 and num_envs >= g * g:
            return g * g
    return 1


def _slot_origins(k: int, radius: float) -> np.ndarray:
    g = int(round(np.sqrt(k)))
    ij = np.stack(np.meshgrid(np.arange(g), np.arange(g), indexing="ij"), -1).reshape(-1, 2)
    return (ij - (g - 1) / 2.0) * (2.0 * radius)


def build_arena(body: Body, num_envs: int, radius: float, collisions: bool,
                world: World | None = None) -> Arena:
    """Compile the world(s) for `num_envs` envs of `body` with cells of half-width `radius`;
    with a `world` other than the flat one, one agent per world and what the world adds."""
    if num_envs < 1:
        raise ConfigError(f"task.num_envs must be >= 1, got {num_envs}")
    if radius <= 0:
        raise ConfigError(f"task.env_radius must be > 0, got {radius:g}")
    agent_model = body.spec.compile()
    if world is not None and world.name != "flat":
        if collisions:
            raise ConfigError(f"task.world={world.name} needs task.collisions=false")
        spec = body.spec.copy()
        world.add_to(spec, agent_model)
        try:
            model = spec.compile()
        except ValueError as e:
            reraise_machine(e, f"compiling the {world.name} world")
            raise ModelError(f"the {world.name} world does not compile with this creature: "
                             f"{str(e).splitlines()[0]}") from None
        world.after_compile(model)
        return Arena(model, agent_model, num_envs, 1, np.zeros((1, 2)), spec)
    k = agents_per_world(num_envs, collisions)
    origins = _slot_origins(k, radius)
    if k == 1:
        return Arena(agent_model, agent_model, num_envs, 1, np.zeros((1, 2)))
    world_spec = body.spec.copy()
    root = world_spec.body(body.root)
    root.pos = [origins[0, 0], origins[0, 1], root.pos[2]]
    for slot in range(1, k):
        child = body.spec.copy()
        frame = world_spec.worldbody.add_frame(pos=[origins[slot, 0], origins[slot, 1], 0.0])
        # attaching copies the subtree with its motors, sensors and contact excludes
        frame.attach_body(child.body(body.root), prefix=f"agent{slot}/")
    model = world_spec.compile()
    sizes = ("nq", "nv", "nu", "nsensordata", "njnt", "nexclude")
    for s in sizes:
        if getattr(model, s) != k * getattr(agent_model, s):
            raise ModelError(f"the creature does not replicate cleanly: {s} of {k} agents is "
                             f"{getattr(model, s)}, not {k} x {getattr(agent_model, s)}")
    return Arena(model, agent_model, num_envs // k, k, origins)
