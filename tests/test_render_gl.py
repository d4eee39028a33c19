"""The GL backend is found by trying: each branch on this machine's real libraries.

Backends are made to fail for real, not mocked: GLFW with DISPLAY naming a display that does not
exist, OSMesa where libOSMesa is not installed (skipped where it is).
"""

from __future__ import annotations

import ctypes.util
import subprocess
import sys

import pytest

from darlei.render import RenderError, gl
from tests.render_support import NO_DISPLAY, env

needs_egl = pytest.mark.skipif(ctypes.util.find_library("EGL") is None,
                               reason="no libEGL here (apt-get install libegl1 libegl-mesa0)")
without_osmesa = pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None,
                                    reason="libOSMesa is installed: OSMesa cannot be made to fail")


def test_candidates_follow_the_display_and_the_override():
    assert gl.candidates(env()) == ["egl", "osmesa"]
    assert gl.candidates(env(DISPLAY=":0")) == ["egl", "osmesa", "glfw"]
    assert gl.candidates(env(DARLEI_GL_BACKENDS="osmesa, egl")) == ["osmesa", "egl"]
    assert gl.candidates(env(DARLEI_GL_BACKENDS="none")) == []
    with pytest.raises(RenderError, match="'vulkan' is not a GL backend"):
        gl.candidates(env(DARLEI_GL_BACKENDS="egl,vulkan"))


@needs_egl
def test_egl_is_chosen_without_a_gpu_or_a_display():
    assert gl.choose(env()) == "egl"


@needs_egl
@without_osmesa
def test_a_failed_backend_leaves_the_next_one_usable_in_the_same_process(tmp_path):
    """OSMesa fails first (the bug a user hit), then EGL draws in that same process."""
    code = ("from darlei.render import gl, pictures\n"
            "xml = '<mujoco><worldbody><geom type=\"sphere\" size=\".2\" pos=\"0 0 .3\"/>"
            "</worldbody></mujoco>'\n"
            "assert pictures.picture(xml, 64, 48).std() > 5\n"
            "print(gl.backend())\n")
    out = subprocess.run([sys.executable, "-c", code], env=env(DARLEI_GL_BACKENDS="osmesa,egl"),
                         capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "egl"


@needs_egl
def test_the_users_mujoco_gl_is_honoured_and_nothing_else_is_tried():
    assert gl.choose(env(MUJOCO_GL="egl", DARLEI_GL_BACKENDS="osmesa")) == "egl"
    # GLFW is no candidate without a display, but named by the user it is tried, and when it
    # fails darlei says so instead of falling back to EGL, which works here
    with pytest.raises(RenderError, match=r"^MUJOCO_GL=glfw does not work here"):
        gl.choose(env(MUJOCO_GL="glfw"))


def test_the_users_backend_failing_is_one_line_naming_it():
    with pytest.raises(RenderError) as err:
        gl.choose(env(MUJOCO_GL="glfw", DISPLAY=NO_DISPLAY))
    msg = str(err.value)
    assert msg.startswith("MUJOCO_GL=glfw does not work here")
    assert "\n" not in msg and "unset MUJOCO_GL" in msg


@without_osmesa
def test_the_users_osmesa_without_libosmesa_is_one_line():
    with pytest.raises(RenderError) as err:
        gl.choose(env(MUJOCO_GL="osmesa"))
    msg = str(err.value)
    assert msg.startswith("MUJOCO_GL=osmesa does not work here") and "\n" not in msg
    assert "libosmesa6" in msg and "OSMesaCreateContextExt" in msg


def test_none_working_is_one_line_with_what_was_tried_and_how_to_enable():
    with pytest.raises(RenderError) as err:
        gl.choose(env(DARLEI_GL_BACKENDS="glfw", DISPLAY=NO_DISPLAY))
    msg = str(err.value)
    assert msg.startswith("no OpenGL backend works here (tried glfw: ")
    assert "\n" not in msg and "libegl-mesa0" in msg and "libosmesa6" in msg
    with pytest.raises(RenderError, match="names none to try"):
        gl.choose(env(DARLEI_GL_BACKENDS="none"))


def test_invalid_or_disabling_mujoco_gl_is_one_line_without_importing_mujoco():
    with pytest.raises(RenderError, match="'bogus' is not a MuJoCo GL backend"):
        gl.choose(env(MUJOCO_GL="bogus"))
    with pytest.raises(RenderError, match="turns rendering off"):
        gl.choose(env(MUJOCO_GL="off"))
    code = "import sys, darlei.render.gl; assert 'mujoco' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], env=env(MUJOCO_GL="bogus"), check=True,
                   timeout=60)


def test_the_answer_is_kept_for_the_process():
    code = ("import os\n"
            "from darlei.render import RenderError, gl\n"
            "def answer():\n"
            "    try:\n"
            "        return gl.backend()\n"
            "    except RenderError as e:\n"
            "        return str(e)\n"
            "first = answer()\n"
            "os.environ['DARLEI_GL_BACKENDS'] = 'egl'\n"
            "assert answer() == first, (first, answer())\n"
            "print(first)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env(DARLEI_GL_BACKENDS="none"),
                         capture_output=True, text=True, timeout=60, check=True)
    assert "names none to try" in out.stdout
