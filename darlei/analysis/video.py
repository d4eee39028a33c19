"""Films of trained agents: the checkpoint's deterministic policy driving one env of its task.

The checkpoint holds the MJCF and the config it was trained with, so the film needs no other
file. The task is rebuilt with one env and no inter-agent collisions; episodes that end are reset
by the task as in training, so a creature that falls is seen starting again.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from darlei.analysis import render
from darlei.errors import CheckpointError
from darlei.seeding import derive_seed
from darlei.store.artifacts import RunLayout


def film_checkpoint(checkpoint: Path, out: Path, *, seconds: float = 8.0, fps: int = 30,
                    width: int = 640, height: int = 480, seed: int | None = None) -> Path:
    """Write an MP4 of the checkpoint's policy walking for `seconds`; the path written."""
    from darlei.rl.checkpoint import load_policy
    from darlei.tasks.locomotion import LocomotionTask

    net, config, data = load_policy(Path(checkpoint))
    task_cfg = dataclasses.replace(config.task, num_envs=1, collisions=False, backend="cpu",
                                   nthread=1)
    run_seed = config.seed if seed is None else seed
    task = LocomotionTask(data["xml"], task_cfg, seed=derive_seed(run_seed, "video"))
    try:
        if task.obs_dim != net.obs_dim or task.act_dim != net.act_dim:
            raise CheckpointError(f"checkpoint {checkpoint} does not fit its own task "
                                  f"(obs {net.obs_dim} vs {task.obs_dim})")
        model, _ = render.compile_picture(data["xml"], width, height)
        if model.nq != task.physics.qpos.shape[1]:
            raise render.RenderError(f"the picture model of {checkpoint} has nq {model.nq}, "
                                     f"the task {task.physics.qpos.shape[1]}")
        steps_per_frame = max(1, round(1.0 / (fps * task.dt)))
        n_frames = max(1, int(seconds * fps))
        obs = task.reset()
        count = 0

        def next_qpos() -> np.ndarray | None:
            nonlocal obs, count
            if count >= n_frames:
                return None
            if count > 0:
                for _ in range(steps_per_frame):
                    with torch.inference_mode():
                        obs, *_ = task.step(net.act(obs))
            count += 1
            return task.physics.qpos[0].detach().cpu().numpy().astype(np.float64)

        frames = render.film(model, next_qpos, width=width, height=height, max_frames=n_frames)
    finally:
        task.close()
    return render.write_video(out, frames, fps=round(1.0 / (steps_per_frame * task.dt)))


def film_agent(run_dir: Path, agent_id: str, out: Path, **kwargs: object) -> Path:
    """Film agent `agent_id` of the run in `run_dir` from its checkpoint."""
    ckpt = RunLayout(run_dir).agent_dir(agent_id) / "checkpoint.pt"
    if not ckpt.is_file():
        raise CheckpointError(f"agent {agent_id!r} has no checkpoint ({ckpt} is missing: "
                              "not trained yet, or failed)")
    return film_checkpoint(ckpt, out, **kwargs)
