"""Frames of a VectorEnv's envs, drawn by darlei/render as its films are.

One picture model (the creature, or the task's world spec with its terrain and objects,
decorated as a film frame) and one GL context serve every env: each frame puts one env's
state into it and follows that env's root with a camera at a fixed distance and height.
"""

from __future__ import annotations

import mujoco
import numpy as np

from darlei.render import RenderError
from darlei.render.offscreen import Offscreen
from darlei.render.pictures import FILM, compile_picture, framing_camera
from darlei.tasks.locomotion import LocomotionTask


class EnvFrames:
    """Draws (height, width, 3) uint8 frames of a task's envs; close it when done."""

    def __init__(self, task: LocomotionTask, width: int, height: int) -> None:
        source = task.arena.spec if task.arena.spec is not None else task.body.spec
        # the floor reaches beyond the farthest env by what 3 m/s covers in an episode
        reach = float(task.origins.abs().max()) + 3.0 * task.cfg.episode_length * task.dt
        self.model, self.data = compile_picture(source, width, height, FILM, floor_reach=reach)
        task.world.after_compile(self.model)  # the terrain's samples
        # a world's terrain makes the model's extent hundreds of metres, and MuJoCo's clipping
        # planes scale with it (the near one then lies beyond the creature): keep them at
        # 2 cm and 200 m at most
        vis, extent = self.model.vis.map, float(self.model.stat.extent)
        vis.znear = min(vis.znear, 0.02 / extent)
        vis.zfar = min(vis.zfar, 200.0 / extent)
        self._task = task
        if self.model.nq * task.num_envs != task.physics.qpos.numel():
            raise RenderError(f"the picture model has nq {self.model.nq}, the task's envs "
                              f"{task.physics.qpos.numel() // task.num_envs}")
        self._cam = framing_camera(self.model, self.data, azimuth=110.0, elevation=-18.0)
        self._cam.distance = max(self._cam.distance, 1.8)
        free = np.flatnonzero(self.model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))
        self._root = int(self.model.jnt_bodyid[free[0]]) if free.size else 1
        self._offset = self._cam.lookat[:2] - self.data.xpos[self._root, :2]
        self._target = Offscreen(width, height)
        try:
            self._view = self._target.view(self.model, width, height, shadows=FILM.shadows,
                                           reflections=FILM.reflections)
        except RenderError:
            self._target.close()
            raise

    def frames(self) -> tuple[np.ndarray, ...]:
        """One frame per env, in env order, of the task's current state."""
        qpos = self._task.physics.qpos.detach().cpu().reshape(self._task.num_envs, -1)
        out = []
        for q in qpos.numpy():
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self.data)
            self._cam.lookat[:2] = self.data.xpos[self._root, :2] + self._offset
            out.append(self._view.render(self.data, self._cam))
        return tuple(out)

    def close(self) -> None:
        self._view.close()
        self._target.close()
