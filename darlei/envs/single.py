"""One creature in one darlei world as a `gymnasium.Env`: what `gymnasium.make` builds.

It is the VectorEnv's task (vector.py) with one env and autoreset DISABLED, so the creature,
world, observation, reward and episode ends are those darlei trains on, and gymnasium's tools
made for single envs (`check_env`, its wrappers, `make_vec(..., vectorization_mode="sync")`)
run on it. An episode that ended is restarted by `reset()`; stepping it before is an
`EnvError`. The task steps one world on one MuJoCo thread (`task.nthread=1` unless the config
or overrides say otherwise): for many envs, the batched VectorEnv is the fast way.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode

from darlei import config as cfg
from darlei.envs.vector import RENDER_MODES, make_vec_env
from darlei.errors import EnvError

if TYPE_CHECKING:
    from darlei.morphology.genome import Genome
    from darlei.tasks.locomotion import LocomotionTask


class LocomotionEnv(gymnasium.Env):
    """One env of `body` in `world`; the arguments are `make_vec_env`'s (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES)}

    def __init__(self, body: Genome | str | Path | None = None, world: str = "flat", *,
                 config: cfg.RunConfig | None = None,
                 overrides: tuple[str, ...] | list[str] = (), seed: int = 0,
                 device: str = "cpu", render_mode: str | None = None, width: int = 320,
                 height: int = 240) -> None:
        base = config if config is not None else cfg.preset(cfg.DEFAULT_PRESET)
        if base.task.nthread == 0:  # all cores for one world is only overhead
            base = cfg.override(base, ["task.nthread=1"])
        self._vec = make_vec_env(body, 1, world, config=base, overrides=overrides, seed=seed,
                                 device=device, autoreset_mode=AutoresetMode.DISABLED,
                                 render_mode=render_mode, width=width, height=height)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self._vec.metadata["render_fps"]}
        self._ended = False

    @property
    def task(self) -> LocomotionTask:
        """The one-env task stepped underneath."""
        return self._vec.task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """The start of an episode; `seed` rebuilds the task with that training seed, as
        the VectorEnv's does. `options` are accepted and unused."""
        super().reset(seed=seed)
        obs, _ = self._vec.reset(seed=seed)
        self._ended = False
        return obs[0], {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step with an (act_dim,) action in [-1, 1] (clipped by the task)."""
        if self._ended:
            raise EnvError("the episode ended (terminated or truncated): call reset() before "
                           "stepping again")
        obs, reward, term, trunc, info = self._vec.step(
            np.asarray(action, dtype=np.float32).reshape(1, -1))
        self._ended = bool(term[0] or trunc[0])
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), {
            "progress": float(info["progress"][0]), "unstable": bool(info["unstable"][0])}

    def render(self) -> np.ndarray | None:
        """A (height, width, 3) uint8 frame with render_mode 'rgb_array', else None."""
        frames = self._vec.render()
        return None if frames is None else frames[0]

    def close(self) -> None:
        self._vec.close()
