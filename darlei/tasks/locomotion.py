"""The batched locomotion task: walk towards a target 1000 m along +x.

On flat ground (`task.world=flat`) or on DERL's variable terrain (`task.world=variable`,
darlei/worlds: the env spawns on a random corridor, falls are measured above the ground under
the torso, the corridor's edges end the episode, and a height map follows the paper's
observation; docs/worlds.md).

Isaac-Gym style: `reset() -> obs`, `step(actions) -> obs, reward, terminated, truncated, info`,
everything a (N, ...) torch tensor and nothing looping over envs in Python. Envs that end are
reset inside `step`; the returned observation of a reset env is computed from the state actually
applied, `info["final_obs"]` holds the observation that ended the episode, and `truncated` is set
on the very transition that hit the time limit (upstream set it one step late; docs/task.md).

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
from darlei.tasks.observation import obs_dim, observe, quat_axes, scale_to_unit
from darlei.tasks.reward import reward_terms, total_reward
from darlei.threads import torch_threads
from darlei.worlds.variable import VariableWorld, horizontal_reach

UNSTABLE_WINDOW = 100
"""Control steps over which the unstable fraction is judged (see `max_unstable_fraction`)."""
_MIN_STEPS_FOR_ERROR = 10


class LocomotionTask:
    """N envs of one creature (MJCF text) walking to a target fixed relative to each env origin."""

    def __init__(self, xml: str, cfg: TaskConfig, seed: int,
                 device: str | torch.device = "cpu") -> None:
        if cfg.substeps < 1 or cfg.episode_length < 1 or cfg.timestep <= 0:
            raise ConfigError("task needs substeps >= 1, episode_length >= 1 and timestep > 0")
        self.cfg = cfg
        self.device = torch.device(device)
        self.num_envs = cfg.num_envs
        body = load_task_body(xml, cfg)
        self.body = body
        self.world = VariableWorld(cfg, seed, self.device) if cfg.world == "variable" else None
        arena = build_arena(body, cfg.num_envs, cfg.env_radius, cfg.collisions, self.world)
        self.arena = arena
        self.physics = make_physics(arena.model, arena.num_worlds, backend=cfg.backend,
                                    nthread=cfg.nthread, max_velocity=cfg.max_velocity,
                                    device=self.device, current_outputs=False)
        m = arena.agent_model
        self._k = arena.agents_per_world
        self._nq, self._nv, self._nu = m.nq, m.nv, m.nu
        self.act_dim = m.nu
        self.num_feet = len(body.feet)
        self.obs_dim = obs_dim(m.nu, self.num_feet, cfg.full_foot_wrench)
        if self.world is not None:
            self.obs_dim += self.world.obs_size  # the height map, after the paper's columns
            self._reach = horizontal_reach(m)
        self.dt = cfg.substeps * cfg.timestep
        self.termination_height = cfg.termination_fraction * body.reference_height
        self.unstable_resets = 0
        self._setup_indices(m)
        self._setup_state(arena)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(derive_seed(seed, "task", "reset"))
        self._unstable_history: deque[int] = deque(maxlen=UNSTABLE_WINDOW)
        self._obs = torch.zeros(self.num_envs, self.obs_dim, dtype=torch.float32,
                                device=self.device)

    # --- setup --------------------------------------------------------------------------------

    def _setup_indices(self, m: mujoco.MjModel) -> None:
        dev, f64 = self.device, torch.float64
        joints = m.actuator_trnid[:, 0]
        self._act_qadr = torch.as_tensor(m.jnt_qposadr[joints], device=dev)
        self._act_vadr = torch.as_tensor(m.jnt_dofadr[joints], device=dev)
        limited = m.jnt_limited[joints].astype(bool)
        rng = np.where(limited[:, None], m.jnt_range[joints], np.array([-np.pi, np.pi]))
        self._act_low = torch.as_tensor(rng[:, 0], dtype=f64, device=dev)
        self._act_high = torch.as_tensor(rng[:, 1], dtype=f64, device=dev)
        self._foot_cols = torch.as_tensor(foot_sensor_columns(m, self.body.feet).reshape(-1),
                                          device=dev)
        # every non-root joint is reset to 0 + noise, clamped into its range
        j = np.arange(1, m.njnt)
        self._jq = torch.as_tensor(m.jnt_qposadr[j], device=dev)
        self._jv = torch.as_tensor(m.jnt_dofadr[j], device=dev)
        jl = m.jnt_limited[j].astype(bool)
        self._j_low = torch.as_tensor(np.where(jl, m.jnt_range[j, 0], -np.inf), dtype=f64, device=dev)
        self._j_high = torch.as_tensor(np.where(jl, m.jnt_range[j, 1], np.inf), dtype=f64, device=dev)

    def _setup_state(self, arena) -> None:
        n, k, dev, f64 = self.num_envs, self._k, self.device, torch.float64
        qpos0 = torch.as_tensor(arena.model.qpos0, dtype=f64).view(k, self._nq)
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
        self.tiles = torch.zeros(n, dtype=torch.int64, device=dev)  # terrain instance of each env
        self._height = torch.zeros(n, dtype=f64, device=dev)  # torso height above the ground
        if self.world is not None:
            self._hmap = torch.zeros(n, self.world.obs_size, dtype=f64, device=dev)

    # --- state transfer -----------------------------------------------------------------------

    def _read_state(self) -> None:
        """Copy the physics state into the task's (N, .) float64 buffers (one copy per field)."""
        w, k, p = self.arena.num_worlds, self._k, self.physics
        self._qpos.view(w, k, self._nq).copy_(p.qpos.view(w, k, self._nq))
        self._qvel.view(w, k, self._nv).copy_(p.qvel.view(w, k, self._nv))
        ns = self._sens.shape[1]
        self._sens.view(w, k, ns).copy_(p.sensordata.view(w, k, ns))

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
        if self.world is not None:
            self._place_on_terrain(ids, qpos)
        # worlds shared with agents that keep going are written whole, their agents unchanged
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        worlds = torch.unique(self._world_of_env[ids])
        k = self._k
        q_w = self._qpos.view(-1, k * self._nq)[worlds]
        v_w = self._qvel.view(-1, k * self._nv)[worlds]
        self.physics.set_state(worlds.to(self.physics.device), q_w.to(self.physics.device),
                               v_w.to(self.physics.device))
        self._actions[ids] = 0.0
        self._ep_len[ids] = 0

    def _place_on_terrain(self, ids: torch.Tensor, qpos: torch.Tensor) -> None:
        """Move resetting envs to a random terrain instance, lifted by the ground under them."""
        assert self.world is not None
        tiles, origin = self.world.draw_origins(ids.numel())
        self.tiles[ids] = tiles
        self.origins[ids] = origin
        self.targets[ids] = origin + torch.tensor([self.cfg.target_distance, 0.0],
                                                  dtype=origin.dtype, device=origin.device)
        qpos[:, 0:2] += origin
        qpos[:, 2] += self.world.spawn_lift(qpos[:, 0:2], self._reach)

    # --- observation, reward ------------------------------------------------------------------

    def _observe(self, changed: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """(obs float64, up, heading, joint_pos_unit, joint_vel_scaled) from the buffers.

        `changed`: on variable terrain, only these envs moved since the last call (the ones
        reset in a step), so only their height maps are read again."""
        q, v, cfg = self._qpos, self._qvel, self.cfg
        pos = q[:, 0:3].clone()
        pos[:, 0:2] -= self.origins
        to_target = self.targets - q[:, 0:2]
        jpos = scale_to_unit(q[:, self._act_qadr], self._act_low, self._act_high)
        jvel = v[:, self._act_vadr] * cfg.dof_velocity_scale
        wrench = self._sens[:, self._foot_cols].view(-1, self.num_feet, 2, 3)
        world = self.world
        if world is not None:
            ground = world.ground(q[:, 0:2])
            pos[:, 2] -= ground
            self._height = pos[:, 2]
        obs, up, heading = observe(pos, q[:, 3:7], v[:, 0:3], v[:, 3:6], to_target, jpos, jvel,
                                   wrench, self._actions, cfg.contact_force_scale,
                                   cfg.full_foot_wrench)
        if world is not None:
            rows = slice(None) if changed is None else changed
            ax = quat_axes(q[rows, 3:7])[0]
            yaw = torch.atan2(ax[:, 1], ax[:, 0])
            self._hmap[rows] = world.observe(q[rows, 0:2], yaw, ground[rows])
            obs = torch.cat((obs, self._hmap), dim=-1)
        return obs, up, heading, jpos, jvel

    def _potential_now(self) -> torch.Tensor:
        return -torch.linalg.vector_norm(self.targets - self._qpos[:, 0:2], dim=-1) / self.dt

    # --- public API ---------------------------------------------------------------------------

    def reset(self) -> torch.Tensor:
        """Reset every env; (N, obs_dim) float32 first observations."""
        with self._task_threads():
            return self._reset_all()

    def _reset_all(self) -> torch.Tensor:
        self._reset_envs(torch.arange(self.num_envs, device=self.device))
        self._read_state()
        self._potential = self._potential_now()
        obs = self._observe()[0]
        self._obs.copy_(obs)
        return self._obs.clone()

    def begin_training(self) -> None:
        """Called by the trainer once, after its first `reset()`: with `task.random_episode_start`
        every env's episode clock (steps towards the time limit) is drawn uniformly from
        [0, episode_length), so the envs' episodes end out of step from the first one on, as
        legged-robot trainers do. Evaluation and rendering reset without it (whole episodes)."""
        if self.cfg.random_episode_start:
            clocks = torch.randint(0, self.cfg.episode_length, (self.num_envs,),
                                   generator=self._gen)
            self._ep_len.copy_(clocks.to(self.device))

    def step(self, actions: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Apply clipped actions for `substeps` physics steps; see the module docstring."""
        if actions.shape != (self.num_envs, self.act_dim):
            raise ValueError(f"actions must be ({self.num_envs}, {self.act_dim}), got "
                             f"{tuple(actions.shape)}")
        with self._task_threads():
            return self._step(actions)

    def _step(self, actions: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        cfg = self.cfg
        self._actions.copy_(actions.detach().to(self._actions).clamp(-1.0, 1.0))
        self._write_ctrl(self._actions)
        bad_worlds = self.physics.step(cfg.substeps)
        unstable = bad_worlds.to(self.device)[self._world_of_env]
        self._read_state()
        obs, up, heading, jpos, jvel = self._observe()
        potential = self._potential_now()
        progress = potential - self._potential
        self._potential = potential
        terms = reward_terms(progress, up, heading, self._actions, jvel, jpos, cfg)
        if self.world is None:
            fallen = self._qpos[:, 2] < self.termination_height
            edge = far = None
        else:  # height above the ground under the torso; the corridor's edges and end
            fallen = self._height < self.termination_height
            edge, far = self.world.ends(self._qpos[:, 0:2], self.origins)
        reward = total_reward(terms, fallen, cfg)
        self._ep_len += 1
        if edge is None:
            terminated = fallen & ~unstable
            truncated = ((self._ep_len >= cfg.episode_length) & ~terminated) | unstable
        else:
            terminated = (fallen | edge) & ~unstable
            truncated = (((self._ep_len >= cfg.episode_length) | far) & ~terminated) | unstable
        # an unstable env's last transition is meaningless: no reward, and it bootstraps from
        # the last observation that was still sound
        final_obs = torch.where(unstable.unsqueeze(-1), self._obs.to(obs.dtype), obs)
        reward = torch.where(unstable, torch.zeros_like(reward), reward)
        progress = torch.where(unstable, torch.zeros_like(progress), progress)
        done = terminated | truncated
        n_unstable = int(unstable.sum())
        if n_unstable:
            self.unstable_resets += n_unstable
        self._check_unstable(n_unstable)
        if bool(done.any()):
            ids = done.nonzero().squeeze(-1)
            self._reset_envs(ids)
            self._read_state()
            pot = self._potential_now()
            self._potential = torch.where(done, pot, self._potential)
            obs = self._observe(None if self.world is None else ids)[0]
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
