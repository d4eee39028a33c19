"""Train a darlei body with a learner darlei did not write: Stable-Baselines3's PPO.

darlei's batched task is a gymnasium VectorEnv (`darlei.envs.make_vec_env`, docs/gymnasium.md),
so any learner that speaks gymnasium's vector API can train a creature on exactly what darlei's
own PPO sees: the same MJCF completion, world, observation, reward and episode ends, all N envs
stepped at once by MuJoCo's thread pool. Stable-Baselines3 has its own older VecEnv API (a list
of info dicts, `terminal_observation`, `TimeLimit.truncated`) that resets an env in the step
that ends its episode, so the env is asked for gymnasium's SAME_STEP autoreset (darlei's
default is NEXT_STEP, gymnasium's) and a thin adapter below maps it onto SB3's; observations
are normalized by SB3's VecNormalize.
The body is the packaged quadruped, or any MJCF or genome JSON file (`--body`); `--world`
names a `task.world`. The SB3 model is saved as `--out`/model.zip (or to `--out` itself when
it ends in .zip). `--small` is a run of a few seconds (what the tests run). Usage:

    python examples/07_train_with_another_learner.py [--body FILE] [--world flat] [--envs 64]
                                                     [--steps 200000] [--seed 0] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import darlei


class SB3Adapter(VecEnv):
    """A gymnasium 1.x VectorEnv (SAME_STEP autoreset) as a Stable-Baselines3 VecEnv."""

    def __init__(self, env) -> None:
        self.env = env  # before VecEnv's __init__, which asks it for its render_mode
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seeds[0])
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):  # SAME_STEP: obs[i] already starts the next episode
            infos[i] = {"terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(truncated[i])}
        return obs, reward, done, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self.env, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--body", type=Path, default=None, help="MJCF or genome JSON file")
    ap.add_argument("--world", default="flat")
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200_000, help="env steps to train")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("examples-out/07"),
                    help="a folder for model.zip, or the .zip file itself")
    ap.add_argument("--small", action="store_true", help="8 envs, 256 steps: a smoke run")
    args = ap.parse_args(argv)
    envs, steps, horizon = (8, 256, 16) if args.small else (args.envs, args.steps, 128)
    config = darlei.make_config("smoke" if args.small else None)
    vec = darlei.make_vec_env(args.body, envs, args.world, config=config, seed=args.seed,
                              autoreset_mode="same_step")
    venv = VecNormalize(SB3Adapter(vec), norm_obs=True, norm_reward=False, clip_obs=5.0)
    venv.seed(args.seed)
    model = PPO("MlpPolicy", venv, n_steps=horizon, batch_size=min(4096, envs * horizon),
                n_epochs=4, learning_rate=3e-4, seed=args.seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=steps)
        wall = time.perf_counter() - t0
        # the trained policy's mean action for one horizon: darlei's fitness measure (mean
        # reward per env step)
        obs, rewards = venv.reset(), []
        for _ in range(horizon):
            obs, reward, _, _ = venv.step(model.predict(obs, deterministic=True)[0])
            rewards.append(venv.get_original_reward())
        path = args.out if args.out.suffix == ".zip" else args.out / "model.zip"
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
    finally:
        venv.close()
    result = {"env_steps": float(model.num_timesteps), "wall_s": wall,
              "env_steps_per_s": model.num_timesteps / wall,
              "mean_reward": float(np.mean(rewards))}
    print("  ".join(f"{k} {v:.4g}" for k, v in result.items()))
    return result


if __name__ == "__main__":
    main()
    sys.exit(0)
