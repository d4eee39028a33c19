"""The batched locomotion task: walk towards a target 1000 m along +x.

On the paper's flat ground (`task.world=flat`) or in a world of darlei/worlds (`task.world`:
DERL's variable terrain, its manipulation world and its evaluation tasks; docs/worlds.md). A
world supplies what it adds to the model, the placement at reset, the ground under the torso
(falls are measured above it), its observation entries after the paper's, its reward terms and
its terminations (darlei/worlds/base.py); the creature, the paper's observation and reward
terms and the contract below do not change.

Isaac-Gym style: `reset() -> obs`, `step(actions) -> obs, reward, terminated, truncated, info`,
everything a (N, ...) torch tensor and nothing looping over envs in Python. Envs that end are
reset inside `step`; the returned observation of a reset env is computed from the state actually
applied, `info["final_obs"]` holds the observation that ended the episode, and `truncated` is set
on the very transition that hit the time limit (upstream set it one step late; docs/task.md).
For gymnasium's other autoreset modes (darlei/envs/vector.py) `step(..., autoreset=False)`
leaves ended envs as they are, `step(..., restart=mask)` resets envs after that step's physics
(their transition void) and `reset_envs(mask)` resets some envs between steps.

Simulation and learning must not overlap on a small CPU: `step` returns only after the physics
threads are idle. For the same reason the task's own tensor math runs with one torch thread
(the caller's setting is restored on return): its tensors are small, and torch's OpenMP
workers, which spin after each parallel op, would otherwise hold the cores the simulator
threads need next (measured on 2 busy cores: 4 ms instead of 60-75 ms of CPU per 4096-env step).
"""

from __future__ import annotations

from collections import deque
from contextlib import AbstractContextManager, nullcontext

import mujoco
import numpy as np
import torch

from darlei.config import TaskConfig
from darlei.errors import ConfigError, SimulationError
from darlei.seeding import derive_seed
from darlei.sim import make_physics
from darlei.tasks.arena import build_arena
from darlei.tasks.body import foot_sensor_columns, load_task_body
from darlei.tasks.observation import (
    foot_force_columns,
    obs_dim,
    observe,
    rotation_index,
    scale_to_unit,
)
from darlei.tasks.reward import reward_terms, total_reward
from darlei.tasks.tokens import TokenLayout, layout_from_xml
from darlei.threads import torch_threads
from darlei.worlds.base import Frame
from darlei.worlds.registry import make_world
from darlei.worlds.variable import horizontal_reach

UNSTABLE_WINDOW = 100
"""Control steps over which the unstable fraction is judged (see `max_unstable_fraction`)."""
_MIN_STEPS_FOR_ERROR = 10


def _columns(index: np.ndarray, device: torch.device) -> slice | torch.Tensor:
    """Columns to read: a slice (a view, no gather) where they are consecutive, else indices."""
    index = np.asarray(index, dtype=np.int64)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return torch.as_tensor(index, device=device)


class LocomotionTask:
    """N envs of one creature (MJCF text) walking to a target fixed relative to each env origin."""

    def __init__(self, xml: str, cfg: TaskConfig, seed: int,
                 device: str | torch.device = "cpu") -> None:
        if cfg.substeps < 1 or cfg.episode_length < 1:
            raise ConfigError("task needs substeps >= 1 and episode_length >= 1")
        self.cfg = cfg
        self.xml = xml
        self.device = torch.device(device)
        self.num_envs = cfg.num_envs
        body = load_task_body(xml, cfg)
        self.body = body
        self.world = world = make_world(cfg, seed, self.device)
        arena = build_arena(body, cfg.num_envs, cfg.env_radius, cfg.collisions, world)
        self.arena = arena
        self.physics = make_physics(arena.model, arena.num_worlds, backend=cfg.backend,
                                    nthread=cfg.nthread, max_velocity=cfg.max_velocity,
                                    device=self.device, current_outputs=False)
        m = arena.agent_model
        self._k = arena.agents_per_world
        self._nq, self._nv, self._nu = m.nq, m.nv, m.nu
        self.act_dim = m.nu
        self.num_feet = len(body.feet)
        self.obs_dim = obs_dim(m.nu, self.num_feet, cfg.full_foot_wrench) + world.obs_size
        self.dt = cfg.substeps * float(m.opt.timestep)  # the config's, or the MJCF's own
        self._flat = world.name == "flat"
        self._reach = 0.0 if self._flat else horizontal_reach(m)
        world.bind(cfg.num_envs, self.dt, self._reach, self.device)
        fraction = cfg.termination_fraction if world.fall_fraction is None else world.fall_fraction
        self.termination_height = fraction * body.reference_height
        self.unstable_resets = 0
        self._setup_indices(m)
        self._setup_state(arena)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(derive_seed(seed, "task", "reset"))
        self._unstable_history: deque[int] = deque(maxlen=UNSTABLE_WINDOW)
        self._obs = torch.zeros(self.num_envs, self.obs_dim, dtype=torch.float32,
                                device=self.device)

    def token_layouts(self, max_joints: int = 2, max_limbs: int | None = None
                      ) -> tuple[TokenLayout, ...]:
        """The creature's observation as limb tokens (darlei/tasks/tokens.py), for networks over
        limbs; ModelError in one line for a body with more than `max_joints` actuated joints on
        a limb or more than `max_limbs` limbs."""
        return (layout_from_xml(self.xml, self.cfg.full_foot_wrench, self.world.obs_size,
                                max_joints, max_limbs),)

    # --- setup --------------------------------------------------------------------------------

    def _setup_indices(self, m: mujoco.MjModel) -> None:
        dev, f64 = self.device, torch.float64
        joints = m.actuator_trnid[:, 0]
        self._act_qadr = _columns(m.jnt_qposadr[joints], dev)
        self._act_vadr = _columns(m.jnt_dofadr[joints], dev)
        limited = m.jnt_limited[joints].astype(bool)
        rng = np.where(limited[:, None], m.jnt_range[joints], np.array([-np.pi, np.pi]))
        self._act_low = torch.as_tensor(rng[:, 0], dtype=f64, device=dev)
        self._act_high = torch.as_tensor(rng[:, 1], dtype=f64, device=dev)
        self._foot_cols = _columns(foot_sensor_columns(m, self.body.feet).reshape(-1), dev)
        self._rot_index = rotation_index(dev)
        # every non-root joint is reset to 0 + noise, clamped into its range
        j = np.arange(1, m.njnt)
        self._jq = torch.as_tensor(m.jnt_qposadr[j], device=dev)
        self._jv = torch.as_tensor(m.jnt_dofadr[j], device=dev)
        jl = m.jnt_limited[j].astype(bool)
        self._j_low = torch.as_tensor(np.where(jl, m.jnt_range[j, 0], -np.inf), dtype=f64, device=dev)
        self._j_high = torch.as_tensor(np.where(jl, m.jnt_range[j, 1], np.inf), dtype=f64, device=dev)

    def _setup_state(self, arena) -> None:
        n, k, dev, f64 = self.num_envs, self._k, self.device, torch.float64
        qpos0 = torch.as_tensor(arena.model.qpos0[:k * self._nq], dtype=f64).view(k, self._nq)
        self._init_qpos = qpos0.repeat(arena.num_worlds, 1).to(dev)  # (N, nq): root at MJCF pose
        self._init_qpos[:, self._jq] = 0.0
        origins = torch.as_tensor(arena.origins, dtype=f64).repeat(arena.num_worlds, 1).to(dev)
        self.origins = origins  # (N, 2) each env's origin in its world
        self.targets = origins + torch.tensor([self.cfg.target_distance, 0.0], dtype=f64,
                                              device=dev)
        self._qpos = torch.zeros(n, self._nq, dtype=f64, device=dev)
        self._qvel = torch.zeros(n, self._nv, dtype=f64, device=dev)
        self._sens = torch.zeros(n, arena.agent_model.nsensordata, dtype=f64, device=dev)
        self._potential = torch.zeros(n, dtype=f64, device=dev)
        self._actions = torch.zeros(n, self._nu, dtype=f64, device=dev)
        self._ep_len = torch.zeros(n, dtype=torch.int64, device=dev)
        self._world_of_env = torch.arange(n, device=dev) // k
        self._height = torch.zeros(n, dtype=f64, device=dev)  # torso height above the ground
        w = self.world
        self._obj_q = torch.zeros(n, w.object_nq, dtype=f64, device=dev)  # free bodies' state
        self._obj_v = torch.zeros(n, w.object_nv, dtype=f64, device=dev)
        self._wsens = torch.zeros(n, w.extra_sensors, dtype=f64, device=dev)
        self._ground: torch.Tensor | None = None
        # the current state's vector and distance to the target (`_potential_now`), or None
        self._to_target: torch.Tensor | None = None
        self._distance: torch.Tensor | None = None

    # --- state transfer -----------------------------------------------------------------------

    def _read_state(self) -> None:
        """Copy the physics state into the task's (N, .) float64 buffers (one copy per field).

        A world's free bodies and sensors follow the creature's entries in each physics world
        (one env per world then): the creature's slice goes to the task, the rest to the world."""
        w, k, p = self.arena.num_worlds, self._k, self.physics
        ns = self._sens.shape[1]
        self._to_target = self._distance = None  # of the previous state
        if self._flat or (self._obj_q.shape[1] == 0 and self._wsens.shape[1] == 0):
            self._qpos.view(w, k, self._nq).copy_(p.qpos.view(w, k, self._nq))
            self._qvel.view(w, k, self._nv).copy_(p.qvel.view(w, k, self._nv))
            self._sens.view(w, k, ns).copy_(p.sensordata.view(w, k, ns))
            return
        q, v, s = p.qpos, p.qvel, p.sensordata
        self._qpos.copy_(q[:, :self._nq])
        self._qvel.copy_(v[:, :self._nv])
        self._sens.copy_(s[:, :ns])
        self._obj_q.copy_(q[:, self._nq:])
        self._obj_v.copy_(v[:, self._nv:])
        self._wsens.copy_(s[:, ns:])

    def _frame(self, progress: torch.Tensor | None = None) -> Frame:
        """The state a world reads (views of the task's buffers)."""
        if progress is None:
            progress = torch.zeros_like(self._potential)
        return Frame(self._qpos, self._qvel, self._obj_q, self._obj_v, self._wsens, self.origins,
                     self.targets, progress, self.dt, self._ground)

    def _write_ctrl(self, actions: torch.Tensor) -> None:
        w, k = self.arena.num_worlds, self._k
        self.physics.ctrl.view(w, k, self._nu).copy_(actions.view(w, k, self._nu))

    def _reset_envs(self, ids: torch.Tensor) -> None:
        """Put envs `ids` at the start pose (plus noise) and apply it in their worlds."""
        if ids.numel() == 0:
            return
        cfg, f64 = self.cfg, torch.float64
        nj = self._jq.numel()
        noise_q = (torch.rand(ids.numel(), nj, generator=self._gen, dtype=f64) * 2 - 1)
        noise_v = (torch.rand(ids.numel(), nj, generator=self._gen, dtype=f64) * 2 - 1)
        qpos = self._init_qpos[ids].clone()
        qpos[:, self._jq] = torch.clamp(noise_q.to(self.device) * cfg.reset_joint_noise,
                                        self._j_low, self._j_high)
        qvel = torch.zeros(ids.numel(), self._nv, dtype=f64, device=self.device)
        qvel[:, self._jv] = noise_v.to(self.device) * cfg.reset_velocity_noise
        objects = None if self._flat else self.world.place(ids, qpos, self.origins, self.targets)
        # worlds shared with agents that keep going are written whole, their agents unchanged
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        worlds = torch.unique(self._world_of_env[ids])
        k = self._k
        q_w = self._qpos.view(-1, k * self._nq)[worlds]
        v_w = self._qvel.view(-1, k * self._nv)[worlds]
        if objects is not None:  # one env per world: the world's free bodies follow
            self._obj_q[ids], self._obj_v[ids] = objects
            q_w = torch.cat((q_w, self._obj_q[worlds]), -1)
            v_w = torch.cat((v_w, self._obj_v[worlds]), -1)
        self.physics.set_state(worlds.to(self.physics.device), q_w.to(self.physics.device),
                               v_w.to(self.physics.device))
        self._actions[ids] = 0.0
        self._ep_len[ids] = 0

    # --- observation, reward ------------------------------------------------------------------

    def _observe(self, changed: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """(obs float64, up, heading, joint_pos_unit, joint_vel_scaled) from the buffers.

        `changed`: only these envs moved since the last call (the ones reset in a step), so a
        world reads only their height maps again."""
        q, v, cfg = self._qpos, self._qvel, self.cfg
        pos = q[:, 0:3].clone()
        pos[:, 0:2] -= self.origins
        to_target, distance = self._to_target, self._distance
        if to_target is None or not self._flat:  # only the flat world never moves a target
            to_target, distance = self.targets - q[:, 0:2], None
        jpos = scale_to_unit(q[:, self._act_qadr], self._act_low, self._act_high)
        jvel = v[:, self._act_vadr] * cfg.dof_velocity_scale
        wrench = self._sens[:, self._foot_cols].view(-1, self.num_feet, 2, 3)
        world = self.world
        if not self._flat:
            ground = world.ground(q[:, 0:2])
            self._ground = ground
            if ground is not None:
                pos[:, 2] -= ground
            self._height = pos[:, 2]
        obs, up, heading = observe(pos, q[:, 3:7], v[:, 0:3], v[:, 3:6], to_target, jpos, jvel,
                                   wrench, self._actions, cfg.contact_force_scale,
                                   cfg.full_foot_wrench, distance, self._rot_index)
        if world.obs_size:
            extra = world.observe(self._frame(), changed)
            obs = torch.cat((obs, extra), dim=-1)
        return obs, up, heading, jpos, jvel

    def _potential_now(self) -> torch.Tensor:
        """-distance to the target / dt; the vector and distance are kept for `_observe`."""
        self._to_target = self.targets - self._qpos[:, 0:2]
        self._distance = torch.linalg.vector_norm(self._to_target, dim=-1)
        return -self._distance / self.dt

    # --- public API ---------------------------------------------------------------------------

    def foot_force_columns(self) -> tuple[slice, float] | None:
        """The feet's |force| columns of the observation and their scale (base.py)."""
        if self.num_feet == 0 or self.cfg.full_foot_wrench:
            return None
        return foot_force_columns(self._nu, self.num_feet), float(self.cfg.contact_force_scale)

    def reset(self) -> torch.Tensor:
        """Reset every env; (N, obs_dim) float32 first observations."""
        with self._task_threads():
            return self._reset_all()

    def _reset_all(self) -> torch.Tensor:
        ids = torch.arange(self.num_envs, device=self.device)
        self._reset_envs(ids)
        self._read_state()
        if not self._flat:
            self.world.start(self._frame(), ids)
        self._potential = self._potential_now()
        obs = self._observe()[0]
        self._obs.copy_(obs)
        return self._obs.clone()

    def reset_envs(self, mask: torch.Tensor) -> torch.Tensor:
        """Reset the envs where the (N,) bool `mask` is set, between steps (the others keep
        their state); (N, obs_dim) float32 observations of every env."""
        with self._task_threads():
            mask = mask.to(device=self.device, dtype=torch.bool)
            self._obs.copy_(self._restart(mask))
            return self._obs.clone()

    def _restart(self, done: torch.Tensor) -> torch.Tensor:
        """Reset the envs of the (N,) bool `done` (at least one) after a step; the (N, obs_dim)
        float64 observation of every env from the state now applied."""
        ids = done.nonzero().squeeze(-1)
        self._reset_envs(ids)
        self._read_state()
        if not self._flat:
            self.world.start(self._frame(), ids)
        pot = self._potential_now()
        self._potential = torch.where(done, pot, self._potential)
        return self._observe(None if self._flat else ids)[0]

    def begin_training(self) -> None:
        """Called by the trainer once, after its first `reset()`: with `task.random_episode_start`
        every env's episode clock (steps towards the time limit) is drawn uniformly from
        [0, episode_length), so the envs' episodes end out of step from the first one on, as
        legged-robot trainers do. Evaluation and rendering reset without it (whole episodes)."""
        if self.cfg.random_episode_start:
            clocks = torch.randint(0, self.cfg.episode_length, (self.num_envs,),
                                   generator=self._gen)
            self._ep_len.copy_(clocks.to(self.device))

    def step(self, actions: torch.Tensor, *, autoreset: bool = True,
             restart: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Apply clipped actions for `substeps` physics steps; see the module docstring.

        `autoreset=False`: envs that end are not reset; their returned observation is the one
        that ended the episode (`info["final_obs"]`). `restart` (with autoreset=False): a (N,)
        bool mask of envs to reset after this step's physics (those that ended in the step
        before, for gymnasium's NEXT_STEP): their transition is void (reward 0, neither flag
        set, never unstable) and their returned observation is their new episode's first.
        """
        if actions.shape != (self.num_envs, self.act_dim):
            raise ValueError(f"actions must be ({self.num_envs}, {self.act_dim}), got "
                             f"{tuple(actions.shape)}")
        if restart is not None and autoreset:
            raise ValueError("restart needs autoreset=False")
        with self._task_threads():
            return self._step(actions, autoreset, restart)

    def _step(self, actions: torch.Tensor, autoreset: bool = True,
              restart: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        cfg = self.cfg
        self._actions.copy_(actions.detach())
        if not bool(torch.isfinite(self._actions).all()):  # named, not "unstable" steps later
            raise SimulationError(_not_finite(self._actions))
        self._actions.clamp_(-1.0, 1.0)
        self._write_ctrl(self._actions)
        bad_worlds = self.physics.step(cfg.substeps).to(self.device)
        # the backend reuses its tensor: a copy, expanded to the envs when worlds are shared
        unstable = bad_worlds.clone() if self._k == 1 else bad_worlds[self._world_of_env]
        if restart is not None:  # a stale ended state stepped once more says nothing
            restart = restart.to(device=self.device, dtype=torch.bool)
            unstable &= ~restart
        n_unstable = int(unstable.sum())
        self._read_state()
        potential = self._potential_now()
        progress = potential - self._potential
        world = self.world
        if not self._flat:
            world.advance(self._frame(progress))  # before the observation: a goal reached moves on
        if world.moves_targets:  # a goal reached moved on: the next progress is towards it
            potential = self._potential_now()
        self._potential = potential
        obs, up, heading, jpos, jvel = self._observe()
        terms = reward_terms(progress, up, heading, self._actions, jvel, jpos, cfg)
        ends = None
        if self._flat:
            fallen = self._qpos[:, 2] < self.termination_height
        else:  # height above the ground under the torso; the world's own ends
            fallen = self._height < self.termination_height
            frame = self._frame(progress)  # with the ground under the torsos just read
            world.reward(frame, terms)
            ends = world.ends(frame)
        edge, far = (None, None) if ends is None else ends
        reward = total_reward(terms, fallen, cfg)
        self._ep_len += 1
        timeout = self._ep_len >= cfg.episode_length
        if edge is not None:
            fallen, timeout = fallen | edge, timeout | far
        final_obs = obs
        if n_unstable:  # (without, the masks below change nothing: skipped, a dozen calls less)
            terminated = fallen & ~unstable
            truncated = (timeout & ~terminated) | unstable
            # an unstable env's last transition is meaningless: no reward, and it bootstraps
            # from the last observation that was still sound
            final_obs = torch.where(unstable.unsqueeze(-1), self._obs.to(obs.dtype), obs)
            reward = torch.where(unstable, torch.zeros_like(reward), reward)
            progress = torch.where(unstable, torch.zeros_like(progress), progress)
            self.unstable_resets += n_unstable
        else:
            terminated, truncated = fallen, timeout & ~fallen
        if restart is not None:
            terminated, truncated = terminated & ~restart, truncated & ~restart
            reward = torch.where(restart, torch.zeros_like(reward), reward)
            progress = torch.where(restart, torch.zeros_like(progress), progress)
        done = terminated | truncated
        self._check_unstable(n_unstable)
        if autoreset:
            if bool(done.any()):
                obs = self._restart(done)
        else:
            if restart is not None and bool(restart.any()):
                obs = self._restart(restart)
            if n_unstable:  # an env that blew up shows its last sound observation
                obs = torch.where(unstable.unsqueeze(-1), final_obs, obs)
        self._obs.copy_(obs)
        info = {"final_obs": final_obs.to(torch.float32), "progress": progress.to(torch.float32),
                "unstable": unstable, "terms": terms}
        return self._obs.clone(), reward.to(torch.float32), terminated, truncated, info

    def _check_unstable(self, n_unstable: int) -> None:
        hist = self._unstable_history
        hist.append(n_unstable)
        if len(hist) < _MIN_STEPS_FOR_ERROR:
            return
        frac = sum(hist) / (len(hist) * self.num_envs)
        if frac > self.cfg.max_unstable_fraction:
            raise SimulationError(
                f"simulation unstable: {frac:.1%} of the last {len(hist)} steps' env steps blew "
                f"up (limit {self.cfg.max_unstable_fraction:.1%}); {self.unstable_resets} "
                "unstable resets so far")

    def _task_threads(self) -> AbstractContextManager[None]:
        """One torch thread for the task's own small tensor math on the CPU (module docstring)."""
        return torch_threads(1) if self.device.type == "cpu" else nullcontext()

    def close(self) -> None:
        """Release the physics backend."""
        self.physics.close()


def _not_finite(actions: torch.Tensor) -> str:
    """Why actions with a NaN or an infinity cannot be simulated, naming the envs."""
    nan = torch.isnan(actions).any(dim=1)
    bad = nan | torch.isinf(actions).any(dim=1)
    word = "NaN" if bool(nan.any()) else "infinity"
    first = int(bad.nonzero()[0, 0])
    return (f"actions hold {word} in {int(bad.sum())} of {actions.shape[0]} envs (env {first} "
            "first): the policy gives non-finite actions (a diverged training, or a learner's "
            "bug), which no simulation can take")
