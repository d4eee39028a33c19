"""darlei's batched task as a `gymnasium.vector.VectorEnv`, for learners other than darlei's.

The env is the task darlei trains on (built by `darlei.envs.build.build_task`), not copies of
a one-env gymnasium env: one `step` steps all N envs in MuJoCo's thread pool, and the arrays
it returns are NumPy views of the task's torch tensors (no copy on the CPU; on CUDA one copy
to the host). Each of gymnasium's autoreset modes is the task's own batched reset, never a
loop over envs:

- NEXT_STEP (the default, as gymnasium's own vector envs): the step that ends an episode
  returns its last observation; the next step resets that env after the physics step (its
  action is ignored) and returns the new episode's first observation, reward 0, no flag set.
- SAME_STEP: envs that end are reset inside the step that ends them (what darlei's trainer
  uses); `info["final_obs"]` (an object array, None where no episode ended) holds the
  observation that ended it and `info["final_info"]` the info of that last step.
- DISABLED: envs that end stay as they are until `reset(options={"reset_mask": mask})`;
  stepping them before that is an `EnvError`.

Spaces are float32 Boxes: the observation unbounded (docs/task.md has its layout), the action
in [-1, 1] per motor. `reset(seed=s)` rebuilds the task with training seed s, so it starts
exactly as a training with that seed would (reset noise, goals, objects); `reset()` draws new
episodes from the current stream. docs/gymnasium.md shows its use.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from gymnasium import error, spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from darlei import config as cfg
from darlei.envs.build import body_xml, build_task
from darlei.errors import ConfigError, EnvError, shown
from darlei.seeding import derive_seed

if TYPE_CHECKING:
    from darlei.envs.frames import EnvFrames
    from darlei.morphology.genome import Genome

RENDER_MODES = ("rgb_array",)
_MODE_NAMES = ", ".join(m.name.lower() for m in AutoresetMode)


def _np(t: torch.Tensor) -> np.ndarray:
    """A NumPy view of a CPU tensor (a host copy of a CUDA one)."""
    return t.numpy() if t.device.type == "cpu" else t.cpu().numpy()


def to_autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """`value` as an AutoresetMode: a member, its name ('next_step') or its value ('NextStep');
    ConfigError otherwise."""
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str):
        key = value.replace("_", "").replace("-", "").lower()
        for mode in AutoresetMode:
            if key == mode.value.lower():
                return mode
    raise ConfigError(f"autoreset_mode must be one of {_MODE_NAMES} (or a gymnasium "
                      f"AutoresetMode), got {shown(value)}")


class ResetNeeded(EnvError, error.ResetNeeded):
    """`step()` before the first `reset()` (gymnasium's error, and darlei's)."""


class LocomotionVectorEnv(VectorEnv):
    """N envs of one creature in one darlei world (module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                "render_modes": list(RENDER_MODES)}

    def __init__(self, xml: str, config: cfg.RunConfig, seed: int = 0, device: str = "cpu",
                 render_mode: str | None = None, width: int = 320, height: int = 240,
                 autoreset: AutoresetMode | str = AutoresetMode.NEXT_STEP) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be one of {', '.join(RENDER_MODES)} or None, "
                              f"got {render_mode!r}")
        self.mode = to_autoreset_mode(autoreset)
        self.xml, self.config, self.device = xml, config, device
        self.render_mode, self._size = render_mode, (width, height)
        self.task = build_task(xml, config, seed, device)
        self._seed, self._fresh = seed, True
        self._was_reset = False
        """Whether reset() was called: a step before it read a task that was never reset."""
        self._frames: EnvFrames | None = None
        task = self.task
        self.num_envs = task.num_envs
        # envs whose episode ended in the last step and that were not reset since
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._any_ended = False
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (task.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (task.act_dim,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": self.mode,
                         "render_fps": round(1.0 / task.dt)}

    def _check_open(self) -> None:
        if self.closed:
            raise EnvError("this env is closed (close() was called): make a new one")

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every env at the start of an episode; `seed` rebuilds the task with that training
        seed (module docstring), a list of one seed per env as gymnasium's vector envs take
        (their envs share one task: the same list, the same start; [s, s+1, ...] is s).
        `options={"reset_mask": mask}` resets only the envs of that (N,) bool array."""
        self._check_open()
        mask = self._reset_mask(options)
        seed = self._one_seed(seed)
        if mask is not None:
            if seed is not None:
                raise EnvError("reset: a seed rebuilds the task of every env, so it cannot go "
                               "with a reset_mask; reset with one or the other")
            obs = self.task.reset_envs(torch.from_numpy(mask))
            self._ended &= ~mask
            self._any_ended = bool(self._ended.any())
            return _np(obs), {}
        super().reset(seed=seed)
        if seed is not None and not (self._fresh and seed == self._seed):
            self._close_task()
            self.task = build_task(self.xml, self.config, seed, self.device)
            self._seed = seed
        self._fresh, self._was_reset = False, True
        self._ended[:] = False
        self._any_ended = False
        return _np(self.task.reset()), {}

    def _reset_mask(self, options: dict[str, Any] | None) -> np.ndarray | None:
        """The (N,) bool reset mask of `options`, checked as gymnasium's vector envs do."""
        if not options or "reset_mask" not in options:
            return None
        mask = options["reset_mask"]
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise EnvError(f"options['reset_mask'] must be a NumPy bool array, got {shown(mask)}")
        if mask.shape != (self.num_envs,):
            raise EnvError(f"options['reset_mask'] must have shape ({self.num_envs},), got "
                           f"{mask.shape}")
        if not mask.any():
            raise EnvError("options['reset_mask'] resets no env: set at least one True")
        return mask

    def _one_seed(self, seed: Any) -> int | None:
        """The training seed of `seed` (an int, a list of one per env, or None); EnvError for
        anything else."""
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            if seed < 0:
                raise EnvError(f"reset: a seed must be a non-negative int, got {seed}")
            return int(seed)
        if not isinstance(seed, (list, tuple, np.ndarray)):
            raise EnvError(f"reset: seed must be an int, a list of {self.num_envs} ints (one "
                           f"per env) or None, got {shown(seed)}")
        if len(seed) != self.num_envs:
            raise EnvError(f"reset: a list of seeds needs one per env ({self.num_envs}), got "
                           f"{len(seed)}")
        items = np.asarray(seed, dtype=object)
        nones = np.equal(items, None)
        if nones.all():
            return None
        values = np.asarray(seed) if not nones.any() else items
        if values.dtype.kind not in "iu" or (values < 0).any():
            raise EnvError(f"reset: a list of seeds holds non-negative ints (or only None), "
                           f"got {shown(list(seed))}")
        values = values.astype(np.int64)
        first = int(values[0])
        if np.array_equal(values, first + np.arange(self.num_envs)):
            return first  # gymnasium's meaning of the int seed `first`
        return derive_seed(first, "seed list", values.tobytes().hex())

    def step(self, actions: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env once with (N, act_dim) actions in [-1, 1] (clipped by the task)."""
        self._check_open()
        if not self._was_reset:
            raise ResetNeeded("call reset() before step(): the envs have not been reset")
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.task.device)
        self._fresh = False
        if self.mode is AutoresetMode.SAME_STEP:
            return self._same_step(a)
        restarted = None
        if self._any_ended:
            if self.mode is AutoresetMode.DISABLED:
                ids = np.flatnonzero(self._ended)
                which = f"envs {shown(ids.tolist())} ended and were" if ids.size > 1 else \
                    f"env {ids[0]} ended and was"
                raise EnvError(f"{which} not reset: with autoreset_mode DISABLED, call "
                               "reset(options={'reset_mask': mask}) before stepping again")
            restarted = self._ended
        obs, reward, terminated, truncated, info = self.task.step(
            a, autoreset=False,
            restart=None if restarted is None else torch.from_numpy(restarted))
        term, trunc = _np(terminated), _np(truncated)
        self._ended = term | trunc
        self._any_ended = bool(self._ended.any())
        going = np.ones(self.num_envs, dtype=bool) if restarted is None else ~restarted
        progress, unstable = _np(info["progress"]), _np(info["unstable"])
        return _np(obs), _np(reward), term, trunc, {
            "progress": progress, "_progress": going, "unstable": unstable, "_unstable": going}

    def _same_step(self, a: torch.Tensor
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.task.step(a)
        term, trunc = _np(terminated), _np(truncated)
        done = term | trunc
        progress, unstable = _np(info["progress"]), _np(info["unstable"])
        if not done.any():
            going = np.ones(self.num_envs, dtype=bool)
            return _np(obs), _np(reward), term, trunc, {
                "progress": progress, "_progress": going, "unstable": unstable,
                "_unstable": going}
        going = ~done
        ended = _np(info["final_obs"])[done]
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_obs[done] = np.fromiter(ended, dtype=object, count=len(ended))  # row views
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
        self._check_open()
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


_ORDER = ("make_vec_env(num_envs, body, ...) is deprecated: the body comes first, as the env "
          "id in gymnasium.make_vec: make_vec_env(body, num_envs, ...)")


def current_arguments(body: Any, num_envs: Any, legacy: dict[str, Any], stacklevel: int = 3
                      ) -> tuple[Any, Any]:
    """(body, num_envs) from a call in the current order, or in the old one (the count first)
    or with the body's old name `source` (both with a DeprecationWarning, for one release);
    `legacy` holds the keywords beyond the current ones."""
    if "source" in legacy:
        source = legacy.pop("source")
        if body is not None:
            raise TypeError("make_vec_env got both body and source (the old name of body)")
        warnings.warn("make_vec_env(source=...) is deprecated: the argument is named body",
                      DeprecationWarning, stacklevel=stacklevel)
        body = source
    if legacy:
        raise TypeError(f"make_vec_env got unexpected keyword arguments {sorted(legacy)}")
    if isinstance(body, (int, np.integer)) and not isinstance(body, (bool, np.bool_)):
        warnings.warn(_ORDER, DeprecationWarning, stacklevel=stacklevel)
        # the old second argument was the body; an int there is the new default count
        body, num_envs = (None if isinstance(num_envs, int) else num_envs), int(body)
    return body, num_envs


def make_vec_env(body: Genome | str | Path | None = None, num_envs: int = 64,
                 world: str = "flat", *, config: cfg.RunConfig | None = None,
                 overrides: tuple[str, ...] | list[str] = (), seed: int = 0,
                 device: str = "cpu", autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, width: int = 320, height: int = 240,
                 **legacy: Any) -> LocomotionVectorEnv:
    """`num_envs` envs of `body` in `world` (a `task.world` name) as a gymnasium VectorEnv.

    `body`: a UNIMAL genome, MJCF or genome JSON text, or a path to an MJCF or genome JSON
    file (None: the packaged quadruped). `config` (default: the demo preset) with dotted
    `overrides` ("task.episode_length=500") gives everything else; `seed` is the training
    seed of the first task; `device` where the task's tensors live ('cpu': no copies);
    `autoreset_mode` gymnasium's NEXT_STEP (default), SAME_STEP or DISABLED (module docstring).
    """
    body, num_envs = current_arguments(body, num_envs, legacy)
    base = config if config is not None else cfg.preset(cfg.DEFAULT_PRESET)
    run = cfg.override(base, [*overrides, f"task.num_envs={num_envs}", f"task.world={world}"])
    return LocomotionVectorEnv(body_xml(body, run), run, seed, device, render_mode,
                               width, height, to_autoreset_mode(autoreset_mode))
