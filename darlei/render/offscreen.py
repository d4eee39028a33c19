"""Offscreen drawing with MuJoCo's low-level API: one GL context, reused for many models.

`mujoco.Renderer` takes the backend MuJoCo picked at `import mujoco` and makes a GL context per
renderer; here the backend is the one `gl.backend()` found to work, the context is made once
and each model only gets what depends on it (an MjrContext: its textures, shadow map and
offscreen buffers, and a scene). With Mesa's software renderer the first frame of a new context
costs ~0.2 s (it compiles its shaders per context), more than a whole thumbnail drawn in a
reused one (docs/analysis.md). The MjrContext's font, unused here, is made at the smallest scale.
"""

from __future__ import annotations

from types import TracebackType

import mujoco
import numpy as np

from darlei.errors import one_line
from darlei.render import RenderError, gl

_GL_ERRORS = (ImportError, OSError, RuntimeError, AttributeError, mujoco.FatalError)


class Offscreen:
    """A GL context made current in this thread; `view(model)` draws a model with it."""

    def __init__(self, width: int = 640, height: int = 480) -> None:
        self.backend = gl.backend()
        self._ctx = None
        try:
            self._ctx = gl.context_class(self.backend)(width, height)
            self._ctx.make_current()
        except _GL_ERRORS as e:
            raise RenderError(f"cannot start OpenGL ({self.backend}) in this process: "
                              f"{one_line(e, type(e).__name__)}") from None

    def view(self, model: mujoco.MjModel, width: int, height: int, *, shadows: bool = True,
             reflections: bool = True) -> View:
        """What `model` needs to be drawn at (width x height); close it (or use `with`)."""
        if self._ctx is None:
            raise RenderError("the offscreen context is closed")
        self._ctx.make_current()
        return View(self, model, width, height, shadows=shadows, reflections=reflections)

    def make_current(self) -> None:
        if self._ctx is not None:
            self._ctx.make_current()

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> Offscreen:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class View:
    """One model's MjrContext, scene and pixel buffer, drawn through an `Offscreen` context."""

    def __init__(self, target: Offscreen, model: mujoco.MjModel, width: int, height: int, *,
                 shadows: bool, reflections: bool) -> None:
        self._target = target
        try:
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        except _GL_ERRORS as e:
            raise RenderError(f"cannot draw with OpenGL ({target.backend}): "
                              f"{one_line(e, type(e).__name__)}") from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        if self._con.offWidth < width or self._con.offHeight < height:
            size = f"{self._con.offWidth}x{self._con.offHeight}"
            self.close()
            raise RenderError(f"offscreen buffer {size} is smaller than {width}x{height} "
                              "(raise visual/global offwidth and offheight)")
        self.model = model
        self.scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom + 100))
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(reflections)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._buf = np.empty((height, width, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData, camera: mujoco.MjvCamera) -> np.ndarray:
        """The (height, width, 3) uint8 image of `data` seen by `camera`, top row first."""
        self._target.make_current()
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self._rect, self.scene, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return np.flipud(self._buf).copy()

    def close(self) -> None:
        if getattr(self, "_con", None) is not None:
            self._target.make_current()
            self._con.free()
            self._con = None

    def __enter__(self) -> View:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
