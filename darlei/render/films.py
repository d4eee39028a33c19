"""Films of trained agents: the checkpoint's deterministic policy driving one env of its task.

The checkpoint holds the MJCF and the config it was trained with, so the film needs no other
file; a world of darlei/worlds (terrain, a box) is drawn from the task's own world spec. The task is rebuilt with one env, no inter-agent collisions, the CPU backend and one
thread; episodes that end are reset by the task as in training, so a creature that falls is seen
starting again. The frames are drawn from the decorated picture model (`pictures.decorate`) at
the task's qpos, with a camera that keeps its distance and height and follows the root body.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import mujoco
import numpy as np

from darlei.errors import CheckpointError
from darlei.render import RenderError
from darlei.render.offscreen import Offscreen
from darlei.render.pictures import FILM, compile_picture, framing_camera
from darlei.seeding import derive_seed
from darlei.store.artifacts import RunLayout


def film(model: mujoco.MjModel, qpos_frames: Callable[[], np.ndarray | None], *,
         width: int = 640, height: int = 480, max_frames: int = 600) -> list[np.ndarray]:
    """Frames of `model` at the qpos that `qpos_frames()` yields, until it returns None."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = framing_camera(model, data, azimuth=110.0, elevation=-18.0)
    cam.distance = max(cam.distance, 1.8)
    free = np.flatnonzero(model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))
    root = int(model.jnt_bodyid[free[0]]) if free.size else min(1, model.nbody - 1)
    offset = cam.lookat - data.xpos[root]
    frames = []
    with Offscreen(width, height) as target, target.view(
            model, width, height, shadows=FILM.shadows, reflections=FILM.reflections) as view:
        while len(frames) < max_frames:
            qpos = qpos_frames()
            if qpos is None:
                break
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)
            cam.lookat[:2] = data.xpos[root, :2] + offset[:2]
            frames.append(view.render(data, cam))
    return frames


def write_video(path: Path, frames: list[np.ndarray], fps: int) -> Path:
    """Write an MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) of equal-sized frames.

    ffmpeg's exit status is not seen through imageio, so the file is read back (its frames
    counted, no decoding) before it is renamed into place (`files.write_whole`); a full disk
    leaves no file and is an OSError ENOSPC.
    """
    from darlei.render.files import write_whole

    path = Path(path)
    if not frames:
        raise RenderError(f"no frames to write to {path}")

    def write(tmp: Path) -> None:
        iio.imwrite(tmp, np.stack(frames), plugin="FFMPEG", fps=fps, codec="libx264",
                    macro_block_size=8, ffmpeg_log_level="quiet")
        try:
            written, _ = imageio_ffmpeg.count_frames_and_secs(str(tmp))
        except RuntimeError:  # its message is ffmpeg's whole log
            raise RuntimeError("ffmpeg cannot read back the film it wrote") from None
        if written != len(frames):
            raise RuntimeError(f"ffmpeg wrote {written} of {len(frames)} frames")

    return write_whole(path, write, "video")


def film_checkpoint(checkpoint: Path, out: Path, *, seconds: float = 8.0, fps: int = 30,
                    width: int = 640, height: int = 480, seed: int | None = None) -> Path:
    """Write an MP4 of the checkpoint's policy walking for `seconds`; the path written."""
    import torch

    from darlei.contracts.job import make_job
    from darlei.rl.checkpoint import load_policy
    from darlei.tasks.build import build_task

    net, config, data = load_policy(Path(checkpoint))
    run_seed = config.seed if seed is None else seed
    job = make_job(config, derive_seed(run_seed, "video"), data["xml"])  # the terrain it trained on
    task = build_task(job, num_envs=1, collisions=False, backend="cpu", nthread=1)
    try:
        if task.obs_dim != net.obs_dim or task.act_dim != net.act_dim:
            raise CheckpointError(f"checkpoint {checkpoint} does not fit its own task "
                                  f"(obs {net.obs_dim} vs {task.obs_dim})")
        # the floor reaches 10 m/s x the film's length beyond the view: no creature here is that
        # fast; a world (terrain, objects) is drawn from the spec of the task's own model
        source = task.arena.spec if task.arena.spec is not None else data["xml"]
        model, _ = compile_picture(source, width, height, FILM, floor_reach=10.0 * seconds)
        task.world.after_compile(model)  # the terrain's samples
        if model.nq != task.physics.qpos.shape[1]:
            raise RenderError(f"the picture model of {checkpoint} has nq {model.nq}, "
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

        frames = film(model, next_qpos, width=width, height=height, max_frames=n_frames)
    finally:
        task.close()
    return write_video(out, frames, fps=round(1.0 / (steps_per_frame * task.dt)))


def film_agent(run_dir: Path, agent_id: str, out: Path, **kwargs: object) -> Path:
    """Film agent `agent_id` of the run in `run_dir` from its checkpoint."""
    ckpt = RunLayout(run_dir).agent_dir(agent_id) / "checkpoint.pt"
    if not ckpt.is_file():
        raise CheckpointError(f"agent {agent_id!r} has no checkpoint ({ckpt} is missing: "
                              "not trained yet, or failed)")
    return film_checkpoint(ckpt, out, **kwargs)
