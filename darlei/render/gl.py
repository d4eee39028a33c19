"""Which OpenGL backend draws the pictures: found by trying what works, once per process.

The order: the user's MUJOCO_GL when set (that one only: a user who names a backend gets it or
an error naming it); else EGL (a GPU driver's, or Mesa's, which renders in software without a
GPU), then OSMesa (software), then GLFW when a display exists (DISPLAY or WAYLAND_DISPLAY).
DARLEI_GL_BACKENDS (e.g. `osmesa,egl`, or `none`) replaces that candidate list, for tests and
for a machine where one backend hangs.

A backend is tried in a short subprocess that draws one frame: PyOpenGL fixes its platform at
its first import (mujoco.egl and mujoco.osmesa set PYOPENGL_PLATFORM and refuse to load when it
names the other), so a failed try of one backend in this process would leave it unable to use
the next. The answer, a backend or the reason there is none, is kept for the process's life.
This module does not import mujoco: `import mujoco` itself raises on an invalid MUJOCO_GL.
"""

from __future__ import annotations

import functools
import importlib
import os
import platform
import subprocess
import sys
from collections.abc import Mapping

from darlei.errors import one_line
from darlei.render import RenderError

CANDIDATES_VAR = "DARLEI_GL_BACKENDS"
"""Environment variable with the backends to try, comma-separated, in order (`none`: none)."""

KNOWN = ("egl", "osmesa", "glfw", "glx", "cgl")
"""Backends MuJoCo's Python bindings can make a context with (glx is GLFW on Linux)."""

_AUTO = ("", "enable", "enabled", "on", "true", "1")
"""MUJOCO_GL values that ask for MuJoCo's default: darlei then picks, as if unset."""
_OFF = ("disable", "disabled", "off", "false", "0")

MESA_EGL = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
"""Debian/Ubuntu packages of Mesa's EGL, software rendering included (what EGL loads here)."""

HOW_TO_ENABLE = (f"to get pictures, install Mesa's EGL (apt-get install {MESA_EGL}) or OSMesa "
                 "(apt-get install libosmesa6), or set MUJOCO_GL to a backend that works here")

_HINTS = {
    "egl": f"install an EGL driver: Mesa's (apt-get install {MESA_EGL}) or the GPU's",
    "osmesa": "install OSMesa (apt-get install libosmesa6)",
    "glfw": "GLFW needs a display (DISPLAY or WAYLAND_DISPLAY) and libglfw3",
    "glx": "GLX needs a display (DISPLAY) and libglfw3",
    "cgl": "CGL needs macOS",
}

PROBE_TIMEOUT_S = 60.0

_PROBE = r"""
import sys
try:
    import importlib
    import mujoco
    import numpy as np
    name = sys.argv[1]
    ctx = importlib.import_module("mujoco." + ("glfw" if name == "glx" else name)).GLContext(32, 32)
    ctx.make_current()
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><visual><global offwidth='32' offheight='32'/></visual><worldbody>"
        "<light pos='0 0 3'/><geom type='sphere' size='.3' rgba='1 .2 0 1'/></worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
    scene = mujoco.MjvScene(model, maxgeom=10)
    cam = mujoco.MjvCamera()
    cam.distance = 1.5
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), mujoco.MjvPerturb(), cam,
                           mujoco.mjtCatBit.mjCAT_ALL, scene)
    rect = mujoco.MjrRect(0, 0, 32, 32)
    rgb = np.zeros((32, 32, 3), np.uint8)
    mujoco.mjr_render(rect, scene, con)
    mujoco.mjr_readPixels(rgb, None, rect, con)
    if rgb.max() == 0:
        raise RuntimeError("it drew a black frame")
    con.free()
    ctx.free()
except BaseException as e:
    print("FAIL " + type(e).__name__ + ": " + (" ".join(str(e).split()) or "no message"))
else:
    print("OK")
"""


def probe(name: str, environ: Mapping[str, str] = os.environ) -> str | None:
    """None when backend `name` draws a frame in a fresh process with `environ`, else why not."""
    env = {**environ, "MUJOCO_GL": name}
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE, name], env=env, text=True,
                              capture_output=True, timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"no frame within {PROBE_TIMEOUT_S:.0f} s"
    lines = proc.stdout.strip().splitlines()
    if lines and lines[-1] == "OK":
        return None
    if lines and lines[-1].startswith("FAIL "):
        return _short(lines[-1][5:])
    err = proc.stderr.strip().splitlines()
    return _short(f"the test process died (exit status {proc.returncode})"
                  + (f": {err[-1]}" if err else ""))


def _short(text: str, limit: int = 220) -> str:
    text = one_line(text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _has_display(environ: Mapping[str, str]) -> bool:
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def candidates(environ: Mapping[str, str] = os.environ) -> list[str]:
    """The backends to try when the user set no MUJOCO_GL, in order."""
    listed = environ.get(CANDIDATES_VAR, "").strip().lower()
    if listed:
        names = [n.strip() for n in listed.split(",") if n.strip()]
        if names == ["none"]:
            return []
        bad = [n for n in names if n not in KNOWN]
        if bad:
            raise RenderError(f"{CANDIDATES_VAR}={listed!r}: {bad[0]!r} is not a GL backend "
                              f"(use some of {', '.join(KNOWN)}, or none)")
        return names
    if platform.system() == "Darwin":
        return ["cgl", "glfw"]
    return ["egl", "osmesa", *(["glfw"] if _has_display(environ) else [])]


def mujoco_values(system: str | None = None) -> tuple[str, ...]:
    """The MUJOCO_GL values `import mujoco` accepts on this system (it raises on any other)."""
    system = system or platform.system()
    extra = {"Linux": ("egl", "osmesa", "glx"), "Windows": ("wgl",), "Darwin": ("cgl",)}
    return ("glfw", *extra.get(system, ()))


def check_environment(environ: Mapping[str, str] = os.environ) -> None:
    """RenderError, one line, when MUJOCO_GL holds a value that `import mujoco` refuses (with
    a RuntimeError and a traceback): every command that simulates imports MuJoCo."""
    user = environ.get("MUJOCO_GL", "").strip().lower()
    if user in _OFF or user in _AUTO or user in mujoco_values():
        return
    raise RenderError(f"MUJOCO_GL={environ['MUJOCO_GL'][:40]!r} is not a value MuJoCo accepts: "
                      f"use one of {', '.join(mujoco_values())} (or off), or unset it")


def choose(environ: Mapping[str, str] = os.environ) -> str:
    """The backend to render with (see the module docstring); RenderError, one line, if none."""
    user = environ.get("MUJOCO_GL", "").strip().lower()
    if user in _OFF:
        raise RenderError(f"MUJOCO_GL={user} turns rendering off; unset it to get pictures")
    if user not in _AUTO:
        if user not in KNOWN:
            raise RenderError(f"MUJOCO_GL={user!r} is not a MuJoCo GL backend (use one of "
                              f"{', '.join(KNOWN[:3])}, or unset it and darlei picks one)")
        why = probe(user, environ)
        if why is None:
            return user
        raise RenderError(f"MUJOCO_GL={user} does not work here ({why}): {_HINTS[user]}, or "
                          "unset MUJOCO_GL and darlei tries EGL, then OSMesa")
    names = candidates(environ)
    tried = []
    for name in names:
        why = probe(name, environ)
        if why is None:
            return name
        tried.append(f"{name}: {why}")
    what = f"tried {'; '.join(tried)}" if tried else f"{CANDIDATES_VAR} names none to try"
    raise RenderError(f"no OpenGL backend works here ({what}); {HOW_TO_ENABLE}")


@functools.cache
def _chosen() -> str | RenderError:
    try:
        return choose(os.environ)
    except RenderError as e:
        return e


def backend() -> str:
    """`choose` for this process's environment, decided at the first call and kept."""
    answer = _chosen()
    if isinstance(answer, RenderError):
        raise RenderError(str(answer))
    return answer


def context_class(name: str) -> type:
    """MuJoCo's GLContext class of backend `name` (imports mujoco and, for most, PyOpenGL)."""
    module = importlib.import_module("mujoco." + ("glfw" if name == "glx" else name))
    return module.GLContext
