"""One creature as a gymnasium MuJoCo env: the peer of the batched task in benchmarks.

Same MJCF (completed by darlei.tasks.body), timestep, substeps (frame_skip), observation,
reward, termination and time limit as `LocomotionTask`, computed in NumPy for one env, so
gymnasium's vector envs and Stable-Baselines3 can run it. Needs the bench extra
(`pip install 'darlei[bench]'`, gymnasium[mujoco]).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv

from darlei.config import TaskConfig
from darlei.tasks.body import foot_sensor_columns, load_task_body
from darlei.tasks.observation import obs_dim


def _wrap(a: float) -> float:
    return math.pi - (math.pi - a) % (2.0 * math.pi)


class CreatureEnv(MujocoEnv):
    """One creature walking to (target_distance, 0); see darlei.tasks.observation for the layout."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(self, xml: str, cfg: TaskConfig | None = None, render_mode: str | None = None,
                 **kwargs) -> None:
        self.cfg = cfg or TaskConfig()
        self._body = load_task_body(xml, self.cfg)
        super().__init__(".", self.cfg.substeps, None, render_mode=render_mode, **kwargs)
        m = self.model
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}
        joints = m.actuator_trnid[:, 0]
        self._qadr, self._vadr = m.jnt_qposadr[joints], m.jnt_dofadr[joints]
        limited = m.jnt_limited[joints].astype(bool)
        rng = np.where(limited[:, None], m.jnt_range[joints], np.array([-np.pi, np.pi]))
        self._low, self._high = rng[:, 0], rng[:, 1]
        self._feet = foot_sensor_columns(m, self._body.feet)  # (F, 2, 3)
        j = np.arange(1, m.njnt)
        self._jq, self._jv = m.jnt_qposadr[j], m.jnt_dofadr[j]
        jl = m.jnt_limited[j].astype(bool)
        self._jlow = np.where(jl, m.jnt_range[j, 0], -np.inf)
        self._jhigh = np.where(jl, m.jnt_range[j, 1], np.inf)
        self._target = np.array([self.cfg.target_distance, 0.0])
        self._term_height = self.cfg.termination_fraction * self._body.reference_height
        dim = obs_dim(m.nu, len(self._body.feet), self.cfg.full_foot_wrench)
        self.observation_space = spaces.Box(-np.inf, np.inf, (dim,), np.float64)
        self._actions = np.zeros(m.nu)
        self._potential = 0.0
        self._steps = 0

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = self._body.spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _step_mujoco_simulation(self, ctrl, n_frames) -> None:
        # the force sensors already make mj_step compute what rnePostConstraint would add
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)

    def _potential_now(self) -> float:
        return -float(np.linalg.norm(self._target - self.data.qpos[0:2])) / self.dt

    def _obs(self) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
        cfg, q, v = self.cfg, self.data.qpos, self.data.qvel
        w, x, y, z = q[3:7]
        ax = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
        ay = np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])
        az = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        rot = np.stack((ax, ay, az), -1)
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        to_target = self._target - q[0:2]
        direction = to_target / max(float(np.linalg.norm(to_target)), 1e-9)
        heading = float(ax[0] * direction[0] + ax[1] * direction[1])
        up = float(az[2])
        angle = _wrap(math.atan2(to_target[1], to_target[0]) - yaw)
        jpos = (2.0 * q[self._qadr] - (self._high + self._low)) / (self._high - self._low)
        jvel = v[self._vadr] * cfg.dof_velocity_scale
        wrench = self.data.sensordata[self._feet]  # (F, 2, 3)
        if cfg.full_foot_wrench:
            feet = wrench.reshape(-1)
        else:
            feet = np.linalg.norm(wrench, axis=-1).T.reshape(-1)
        obs = np.concatenate(([q[2]], rot.T @ v[0:3], v[3:6], [yaw, roll, angle, up, heading],
                              jpos, jvel, feet * cfg.contact_force_scale, self._actions))
        return obs, up, heading, jpos, jvel

    def reset_model(self) -> np.ndarray:
        cfg, r = self.cfg, self.np_random
        qpos, qvel = self.init_qpos.copy(), np.zeros(self.model.nv)
        qpos[self._jq] = np.clip(r.uniform(-1, 1, self._jq.size) * cfg.reset_joint_noise,
                                 self._jlow, self._jhigh)
        qvel[self._jv] = r.uniform(-1, 1, self._jv.size) * cfg.reset_velocity_noise
        self.set_state(qpos, qvel)
        self._actions = np.zeros(self.model.nu)
        self._potential = self._potential_now()
        self._steps = 0
        return self._obs()[0]

    def step(self, action):
        cfg = self.cfg
        self._actions = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.do_simulation(self._actions, self.frame_skip)
        obs, up, heading, jpos, jvel = self._obs()
        potential = self._potential_now()
        progress, self._potential = potential - self._potential, potential
        head = 1.0 if heading > cfg.heading_threshold else heading / cfg.heading_threshold
        reward = (cfg.progress_weight * progress + cfg.alive_reward
                  + (cfg.up_reward if up > cfg.up_threshold else 0.0) + cfg.heading_weight * head
                  - cfg.action_cost * float(self._actions @ self._actions)
                  - cfg.energy_cost * float(np.abs(self._actions * jvel).sum())
                  - cfg.joint_limit_cost * int((np.abs(jpos) > cfg.joint_limit_threshold).sum()))
        terminated = bool(self.data.qpos[2] < self._term_height)
        if terminated:
            reward = cfg.death_cost
        self._steps += 1
        truncated = self._steps >= cfg.episode_length and not terminated
        return obs, reward, terminated, truncated, {"progress": progress}
