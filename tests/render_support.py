"""What the rendering tests share: an environment without GL choices, and a skip without GL.

Tests that draw skip, with the reason `darlei.render.gl` gives, on a machine where no OpenGL
backend works (install Mesa's EGL to run them; `.ci/run` does); the tests of the backend choice
itself and of the report without pictures run everywhere.
"""

from __future__ import annotations

import os

import pytest

from darlei.render import RenderError, gl

NO_DISPLAY = ":987"
"""An X display that no server answers (GLFW cannot start on it)."""


def env(**extra: str) -> dict[str, str]:
    """This process's environment without any GL choice, plus `extra`."""
    base = {k: v for k, v in os.environ.items()
            if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY",
                         gl.CANDIDATES_VAR)}
    return {**base, **extra}


def _why_no_gl() -> str | None:
    try:
        gl.backend()
    except RenderError as e:
        return str(e)
    return None


_WHY = _why_no_gl()
needs_gl = pytest.mark.skipif(_WHY is not None, reason=f"cannot draw here: {_WHY}")
"""Skip a test that draws when this process has no working OpenGL backend."""
