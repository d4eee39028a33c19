"""Still pictures of creatures, drawn offscreen from a copy of the MJCF decorated for the eye.

The copy gets a checker floor (added if missing), a sky, an offscreen buffer as large as the
image and more ambient light; the physics of the task is never changed by it. A `Look` says
what a picture may cost: a still for `darlei render` keeps MuJoCo's 4096 shadow map and the
floor's reflection; a report thumbnail keeps the shadows, at 1024 (no visible difference at
320x240), drops the floor's reflection, which draws the scene twice, uploads the builtin
textures (procedural checkers, gradients) at 128 pixels, which look the same at that size,
draws the floor as a large square instead of an infinite plane, and skips anti-aliasing (the
page shows thumbnails at 120x90, and the browser's downscaling smooths the edges).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np

from darlei.errors import ModelError, one_line
from darlei.faults import reraise_machine
from darlei.render import RenderError
from darlei.render.offscreen import Offscreen

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


@dataclass(frozen=True)
class Look:
    """What a picture draws, and so what it costs."""

    shadows: bool = True
    """Shadows of the lights that cast them."""
    reflections: bool = True
    """Reflections in reflective materials (the scene is drawn a second time)."""
    shadow_size: int = 4096
    """Side of the shadow map in pixels (MuJoCo's default: 4096)."""
    texture_size: int | None = None
    """Largest side of builtin (procedural) textures; None keeps the MJCF's."""
    samples: int | None = None
    """Multisamples per pixel (anti-aliasing); None keeps the MJCF's (MuJoCo's default: 4)."""
    finite_floor: bool = False
    """Draw an infinite floor as a square reaching the far clipping plane, in coarse tiles
    (MuJoCo tiles an infinite plane finely up to that plane, which costs more than the creature
    in software). The picture is the same but for where the checker squares fall."""


STILL = Look()
"""`darlei render --out`: everything MuJoCo draws by default."""
THUMBNAIL = Look(shadows=True, reflections=False, shadow_size=1024, texture_size=128, samples=0,
                 finite_floor=True)
"""Report thumbnails (320x240, shown at 120x90, which smooths the edges): see docs/analysis.md."""
FILM = Look(shadows=False, reflections=False, shadow_size=256, finite_floor=True)
"""Film frames: shadows and reflections are ~80 % of a software-drawn frame, the infinite floor
more than half of the rest (a 640x480 frame: ~35 ms, ~14 ms with these)."""


def decorate(xml: str | mujoco.MjSpec, width: int, height: int,
             look: Look = STILL) -> mujoco.MjSpec:
    """The creature's spec (an MJCF, or a copy of a spec such as a task's world with its
    terrain and objects) with a checker floor (added if missing), a sky and a large buffer."""
    if isinstance(xml, mujoco.MjSpec):
        spec = xml.copy()
    else:
        try:
            spec = mujoco.MjSpec.from_string(xml)
        except ValueError as e:
            raise ModelError(f"MJCF does not parse: {one_line(e)}") from None
    spec.visual.global_.offwidth = max(width, spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(height, spec.visual.global_.offheight)
    spec.visual.quality.shadowsize = look.shadow_size
    if look.samples is not None:
        spec.visual.quality.offsamples = look.samples
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    floors = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    if not floors:
        floors = [spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                          size=[50, 50, 0.1])]
    bare = [f for f in floors if not f.material]
    if bare:  # only then: every texture costs its upload, used or not
        spec.add_texture(name="_darlei_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                         rgb1=[0.82, 0.84, 0.87], rgb2=[0.70, 0.72, 0.76])
        mat = spec.add_material(name="_darlei_floor", texrepeat=[1, 1], texuniform=True,
                                reflectance=0.05)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "_darlei_grid"
        for floor in bare:
            floor.material = "_darlei_floor"
            floor.rgba = [1, 1, 1, 1]
    if not any(t.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX for t in spec.textures):
        spec.add_texture(name="_darlei_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                         rgb1=[0.55, 0.70, 0.88], rgb2=[0.95, 0.97, 1.0])
    if look.texture_size is not None:
        for tex in spec.textures:
            if tex.builtin != mujoco.mjtBuiltin.mjBUILTIN_NONE:
                tex.width = min(tex.width, look.texture_size)
                tex.height = min(tex.height, look.texture_size)
    if not spec.worldbody.lights:
        spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], castshadow=True)
    return spec


def compile_picture(xml: str | mujoco.MjSpec, width: int, height: int, look: Look = STILL,
                    floor_reach: float = 0.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The decorated model and its data at the initial pose (forward kinematics done).

    With `look.finite_floor`, the floor reaches `floor_reach` metres beyond the far clipping
    plane around the origin: what a film needs for a creature that walks away from it.
    """
    spec = decorate(xml, width, height, look)
    try:
        model = spec.compile()
    except ValueError as e:
        reraise_machine(e, "compiling the MJCF")
        raise ModelError(f"MJCF does not compile: {one_line(e)}") from None
    if look.finite_floor:  # after compiling, so that the model's extent stays the creature's
        far = float(model.vis.map.zfar * model.stat.extent)
        for i in np.flatnonzero(model.geom_type == _PLANE):
            size = model.geom_size[i]
            if (size[:2] <= 0).any():
                size[:2] = np.where(size[:2] <= 0, far + floor_reach, size[:2])
                size[2] = max(size[2], far / 10)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def creature_extent(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, float]:
    """(centre, radius) of the bounding sphere of the creature's geoms: those of the first
    free-jointed body's tree when there is one (a world's terrain, walls and objects aside),
    else every non-plane geom."""
    sel = np.flatnonzero(model.geom_type != _PLANE)
    free = np.flatnonzero(model.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))
    if free.size:
        root = int(model.jnt_bodyid[free[0]])
        sel = sel[model.body_rootid[model.geom_bodyid[sel]] == root]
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
                 width: int = 640, height: int = 480, look: Look = STILL,
                 target: Offscreen | None = None) -> np.ndarray:
    """One (height, width, 3) uint8 frame of `data` seen by `camera`.

    With `target`, its GL context is used (many pictures, one context); else one is made.
    """
    if target is None:
        with Offscreen(width, height) as own:
            return render_image(model, data, camera, width, height, look, own)
    with target.view(model, width, height, shadows=look.shadows,
                     reflections=look.reflections) as view:
        return view.render(data, camera)


def picture(xml: str, width: int = 640, height: int = 480, look: Look = STILL,
            target: Offscreen | None = None) -> np.ndarray:
    """The creature of an MJCF standing in its initial pose, framed by `framing_camera`."""
    model, data = compile_picture(xml, width, height, look)
    return render_image(model, data, framing_camera(model, data), width, height, look, target)


def write_image(path: Path, image: np.ndarray, *, png_level: int = 6) -> Path:
    """Write a PNG (or any format imageio knows by the suffix) whole, creating the folder.

    `png_level` is the PNG compression level: 1 writes a 320x240 picture in ~3 ms instead of
    ~9 ms, for a file ~20 % larger. The image is encoded in memory, then written
    (`files.write_whole`): a full disk leaves no file and is an OSError ENOSPC.
    """
    from darlei.render.files import write_whole

    path = Path(path)
    extra = {"compress_level": png_level} if path.suffix.lower() == ".png" else {}
    try:
        data = iio.imwrite("<bytes>", image, extension=path.suffix.lower() or ".png", **extra)
    except (OSError, ValueError) as e:
        raise RenderError(f"cannot write image {path}: {e}") from None
    return write_whole(path, lambda tmp: tmp.write_bytes(data), "image")
