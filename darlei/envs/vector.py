"""darlei's batched task as a `gymnasium.vector.VectorEnv`, for learners other than darlei's.

The env is the task darlei trains on (built by `darlei.envs.build.build_task`), not copies of
a one-env gymnasium env: one `step` steps all N envs in MuJoCo's thread pool, and the arrays
it returns are NumPy views of the task's torch tensors (no copy on the CPU; on CUDA one copy
to the host). The task resets envs that end inside `step`, so the autoreset mode is
gymnasium's SAME_STEP: the observation of an env that ended is the first of its new episode,
`info["final_obs"]` (an object array, None where no episode ended) holds the one that ended
it, and `info["final_info"]` the info of that last step. Spaces are float32 Boxes: the
observation unbounded (docs/task.md has its layout), the action in [-1, 1] per motor.
`reset(seed=s)` rebuilds the task with training seed s, so it starts exactly as a training
with that seed would (reset noise, goals, objects); `reset()` draws new episodes from the
current stream. docs/gymnasium.md shows its use.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from gymnasium import error, spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from darlei import config as cfg
from darlei.envs.build import body_xml, build_task
from darlei.errors import ConfigError, DarleiError

if TYPE_CHECKING:
    from darlei.envs.frames import EnvFrames
    from darlei.morphology.genome import Genome

RENDER_MODES = ("rgb_array",)


def _np(t: torch.Tensor) -> np.ndarray:
    """A NumPy view of a CPU tensor (a host copy of a CUDA one)."""
    return t.numpy() if t.device.type == "cpu" else t.cpu().numpy()


class ResetNeeded(DarleiError, error.ResetNeeded):
    """`step()` before the first `reset()` (gymnasium's error, and darlei's)."""


class LocomotionVectorEnv(VectorEnv):
    """N envs of one creature in one darlei world (module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP,
                                "render_modes": list(RENDER_MODES)}

    def __init__(self, xml: str, config: cfg.RunConfig, seed: int = 0, device: str = "cpu",
                 render_mode: str | None = None, width: int = 320, height: int = 240) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be one of {', '.join(RENDER_MODES)} or None, "
                              f"got {render_mode!r}")
        self.xml, self.config, self.device = xml, config, device
        self.render_mode, self._size = render_mode, (width, height)
        self.task = build_task(xml, config, seed, device)
        self._seed, self._fresh = seed, True
        self._was_reset = False
        """Whether reset() was called: a step before it read a task that was never reset."""
        self._frames: EnvFrames | None = None
        task = self.task
        self.num_envs = task.num_envs
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (task.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (task.act_dim,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / task.dt)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every env at the start of an episode; `seed` rebuilds the task with that training
        seed (module docstring). `options` are accepted and unused."""
        super().reset(seed=seed)
        if seed is not None and not (self._fresh and seed == self._seed):
            self._close_task()
            self.task = build_task(self.xml, self.config, seed, self.device)
            self._seed = seed
        self._fresh, self._was_reset = False, True
        return _np(self.task.reset()), {}

    def step(self, actions: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env once with (N, act_dim) actions in [-1, 1] (clipped by the task)."""
        if not self._was_reset:
            raise ResetNeeded("call reset() before step(): the envs have not been reset")
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.task.device)
        obs, reward, terminated, truncated, info = self.task.step(a)
        self._fresh = False
        term, trunc = _np(terminated), _np(truncated)
        done = term | trunc
        progress, unstable = _np(info["progress"]), _np(info["unstable"])
        if not done.any():
            going = np.ones(self.num_envs, dtype=bool)
            return _np(obs), _np(reward), term, trunc, {
                "progress": progress, "_progress": going, "unstable": unstable,
                "_unstable": going}
        going = ~done
        final = _np(info["final_obs"])
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = final[i]
        final_info = {"progress": np.where(done, progress, 0.0).astype(np.float32),
                      "_progress": done, "unstable": unstable & done, "_unstable": done}
        infos = {"progress": np.where(going, progress, 0.0).astype(np.float32),
                 "_progress": going, "unstable": unstable & going, "_unstable": going,
                 "final_obs": final_obs, "_final_obs": done, "final_info": final_info,
                 "_final_info": done}
        return _np(obs), _np(reward), term, trunc, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One (height, width, 3) uint8 frame per env with render_mode 'rgb_array', else None
        (every env is drawn: build a few envs to watch)."""
        if self.render_mode is None:
            return None
        if self._frames is None:
            from darlei.envs.frames import EnvFrames

            self._frames = EnvFrames(self.task, *self._size)
        return self._frames.frames()

    def _close_task(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None
        self.task.close()

    def close_extras(self, **kwargs: Any) -> None:
        self._close_task()


def make_vec_env(num_envs: int = 64, body: Genome | str | Path | None = None,
                 world: str = "flat", *, config: cfg.RunConfig | None = None,
                 overrides: tuple[str, ...] | list[str] = (), seed: int = 0,
                 device: str = "cpu", render_mode: str | None = None, width: int = 320,
                 height: int = 240) -> LocomotionVectorEnv:
    """`num_envs` envs of `body` in `world` (a `task.world` name) as a gymnasium VectorEnv.

    `body`: a UNIMAL genome, MJCF or genome JSON text, or a path to an MJCF or genome JSON
    file (None: the packaged quadruped). `config` (default: the demo preset) with dotted
    `overrides` ("task.episode_length=500") gives everything else; `seed` is the training
    seed of the first task; `device` where the task's tensors live ('cpu': no copies).
    """
    base = config if config is not None else cfg.preset(cfg.DEFAULT_PRESET)
    run = cfg.override(base, [*overrides, f"task.num_envs={num_envs}", f"task.world={world}"])
    return LocomotionVectorEnv(body_xml(body, run.morphology), run, seed, device, render_mode,
                               width, height)
