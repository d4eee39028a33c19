"""An offscreen OpenGL target for MuJoCo that does not depend on when mujoco was imported.

`mujoco.Renderer` takes the GL backend MuJoCo chose at `import mujoco` (GLFW unless MUJOCO_GL
was set by then), so a process that imported mujoco early cannot render headless with it. This
class makes its own context at call time instead: the backend named by MUJOCO_GL, else the one
`gl.default_gl` picks (EGL with an NVIDIA GPU, OSMesa otherwise, GLFW with a display), and draws
with MuJoCo's low-level API (mjv_updateScene, mjr_render, mjr_readPixels).
"""

from __future__ import annotations

import os
from types import TracebackType

import mujoco
import numpy as np

from darlei.analysis.gl import default_gl
from darlei.errors import DarleiError

_BACKENDS = ("osmesa", "egl", "glfw")


class RenderError(DarleiError):
    """Rendering is impossible here (no usable OpenGL backend) or its output cannot be written."""


def backend() -> str:
    """The GL backend to render with (MUJOCO_GL wins; see the module docstring)."""
    name = os.environ.get("MUJOCO_GL", "").strip().lower()
    if name in ("", "1", "on", "true", "enable", "enabled"):
        name = default_gl() or "glfw"
    if name not in _BACKENDS:
        raise RenderError(f"MUJOCO_GL={name!r} cannot render offscreen here "
                          f"(use one of {', '.join(_BACKENDS)})")
    return name


def _context_class(name: str) -> type:
    if name == "osmesa":
        from mujoco.osmesa import GLContext
    elif name == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext


class Offscreen:
    """A (width x height) offscreen buffer bound to one model; use as a context manager."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        name = backend()
        hint = " - install libosmesa6 (CPU) or an EGL driver (GPU), or set MUJOCO_GL"
        try:
            self._ctx = _context_class(name)(width, height)
            self._ctx.make_current()
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except (ImportError, OSError, RuntimeError, AttributeError, mujoco.FatalError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise RenderError(f"cannot start offscreen rendering with {name}: {first}"
                              + hint) from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        if self._con.offWidth < width or self._con.offHeight < height:
            self.close()
            raise RenderError(f"offscreen buffer {self._con.offWidth}x{self._con.offHeight} is "
                              f"smaller than {width}x{height} (raise visual/global offwidth)")
        self.model = model
        self.scene = mujoco.MjvScene(model, maxgeom=10_000)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._buf = np.empty((height, width, 3), dtype=np.uint8)

    def set_effects(self, *, shadows: bool, reflections: bool) -> None:
        """Shadows and reflections cost ~80 % of a software-rendered frame."""
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(reflections)

    def render(self, data: mujoco.MjData, camera: mujoco.MjvCamera) -> np.ndarray:
        """The (height, width, 3) uint8 image of `data` seen by `camera`, top row first."""
        self._ctx.make_current()
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self._rect, self.scene, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return np.flipud(self._buf).copy()

    def close(self) -> None:
        if getattr(self, "_con", None) is not None:
            self._ctx.make_current()
            self._con.free()
            self._con = None
        if getattr(self, "_ctx", None) is not None:
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> Offscreen:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
