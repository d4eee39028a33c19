"""Choosing the OpenGL backend for headless rendering (no mujoco import here).

MuJoCo's own `mujoco.Renderer` takes the backend chosen once at `import mujoco` from MUJOCO_GL
(GLFW when unset, which needs a display). darlei's `offscreen.Offscreen` instead picks at call
time: the user's MUJOCO_GL if set, GLFW when a display exists, else EGL on a machine with an
NVIDIA GPU and OSMesa (software) elsewhere.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path


def default_gl(environ: MutableMapping[str, str] = os.environ) -> str | None:
    """The backend to use when the user set none (None: leave MuJoCo's default, GLFW)."""
    if environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"):
        return None
    return "egl" if Path("/dev/nvidiactl").exists() else "osmesa"


VALID = ("", "osmesa", "egl", "glfw", "glx", "enable", "enabled", "on", "true", "1",
         "disable", "disabled", "off", "false", "0")
"""Values of MUJOCO_GL that `import mujoco` accepts on Linux (any other makes it raise)."""


def check_env(environ: MutableMapping[str, str] = os.environ) -> None:
    """ConfigError for a MUJOCO_GL that would make `import mujoco` fail."""
    value = environ.get("MUJOCO_GL", "").strip().lower()
    if value not in VALID:
        from darlei.errors import ConfigError

        raise ConfigError(f"MUJOCO_GL={value!r} is not a MuJoCo GL backend "
                          "(use osmesa on a CPU machine, egl on a GPU machine)")
