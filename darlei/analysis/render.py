"""Offscreen pictures of creatures, and films of trained agents walking.

Works without a display: `offscreen.Offscreen` makes its own OSMesa (software) or EGL (GPU)
context at call time (or the backend MUJOCO_GL names), however early mujoco was imported.
Pictures are drawn from a copy of the creature's MJCF decorated for the eye (a checker floor, a
sky, an offscreen buffer large enough); the physics of the task is never changed by it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np

from darlei.analysis.offscreen import Offscreen, RenderError
from darlei.errors import ModelError, one_line

__all__ = ["Offscreen", "RenderError", "compile_picture", "decorate", "film", "framing_camera",
           "picture", "render_image", "write_image", "write_video"]

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


def decorate(xml: str, width: int, height: int) -> mujoco.MjSpec:
    """The creature's spec with a checker floor (added if missing), a sky and a large buffer."""
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError as e:
        raise ModelError(f"MJCF does not parse: {one_line(e)}") from None
    spec.visual.global_.offwidth = max(width, spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(height, spec.visual.global_.offheight)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    floors = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    if not floors:
        floors = [spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                          size=[50, 50, 0.1])]
    spec.add_texture(name="_darlei_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=[0.82, 0.84, 0.87], rgb2=[0.70, 0.72, 0.76])
    spec.add_texture(name="_darlei_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                     rgb1=[0.55, 0.70, 0.88], rgb2=[0.95, 0.97, 1.0])
    mat = spec.add_material(name="_darlei_floor", texrepeat=[1, 1], texuniform=True,
                            reflectance=0.05)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "_darlei_grid"
    for floor in floors:
        if not floor.material:
            floor.material = "_darlei_floor"
            floor.rgba = [1, 1, 1, 1]
    if not spec.worldbody.lights:
        spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], castshadow=True)
    return spec


def compile_picture(xml: str, width: int, height: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The decorated model and its data at the initial pose (forward kinematics done)."""
    spec = decorate(xml, width, height)
    try:
        model = spec.compile()
    except ValueError as e:
        raise ModelError(f"MJCF does not compile: {one_line(e)}") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def creature_extent(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, float]:
    """(centre, radius) of the bounding sphere of every non-plane geom (the creature)."""
    sel = np.flatnonzero(model.geom_type != _PLANE)
    if sel.size == 0:
        return np.zeros(3), 0.5
    pos = data.geom_xpos[sel]
    lo = (pos - model.geom_rbound[sel, None]).min(0)
    hi = (pos + model.geom_rbound[sel, None]).max(0)
    centre = (lo + hi) / 2
    return centre, float(np.linalg.norm(hi - lo) / 2)


def framing_camera(model: mujoco.MjModel, data: mujoco.MjData, *, azimuth: float = 135.0,
                   elevation: float = -22.0) -> mujoco.MjvCamera:
    """A free camera that frames the creature from above and the side."""
    centre, radius = creature_extent(model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    cam.distance = max(0.6, 2.6 * radius)
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam


def render_image(model: mujoco.MjModel, data: mujoco.MjData, camera: mujoco.MjvCamera,
                 width: int = 640, height: int = 480) -> np.ndarray:
    """One (height, width, 3) uint8 frame of `data` seen by `camera` (shadows included)."""
    with Offscreen(model, width, height) as target:
        return target.render(data, camera)


def picture(xml: str, width: int = 640, height: int = 480) -> np.ndarray:
    """The creature of an MJCF standing in its initial pose, framed by `framing_camera`."""
    model, data = compile_picture(xml, width, height)
    return render_image(model, data, framing_camera(model, data), width, height)


def write_image(path: Path, image: np.ndarray) -> Path:
    """Write a PNG (or any format imageio knows by the suffix), creating the folder."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, image)
    except (OSError, ValueError) as e:
        raise RenderError(f"cannot write image {path}: {e}") from None
    return path


def write_video(path: Path, frames: list[np.ndarray], fps: int) -> Path:
    """Write an MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) of equal-sized frames."""
    path = Path(path)
    if not frames:
        raise RenderError(f"no frames to write to {path}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, np.stack(frames), plugin="FFMPEG", fps=fps, codec="libx264",
                    macro_block_size=8)
    except (OSError, ValueError, RuntimeError) as e:
        raise RenderError(f"cannot write video {path}: {e}") from None
    return path


def film(model: mujoco.MjModel, qpos_frames: Callable[[], np.ndarray | None], *,
         width: int = 640, height: int = 480, max_frames: int = 600) -> list[np.ndarray]:
    """Frames of `model` at the qpos that `qpos_frames()` yields, until it returns None.

    The camera keeps its distance and height and follows the root (free-jointed) body.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = framing_camera(model, data, azimuth=110.0, elevation=-18.0)
    cam.distance = max(cam.distance, 1.8)
    free = np.flatnonzero(model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))
    root = int(model.jnt_bodyid[free[0]]) if free.size else min(1, model.nbody - 1)
    offset = cam.lookat - data.xpos[root]
    frames = []
    with Offscreen(model, width, height) as target:
        target.set_effects(shadows=False, reflections=False)
        while len(frames) < max_frames:
            qpos = qpos_frames()
            if qpos is None:
                break
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model, data)
            cam.lookat[:2] = data.xpos[root, :2] + offset[:2]
            frames.append(target.render(data, cam))
    return frames
