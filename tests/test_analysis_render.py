"""Offscreen rendering draws the creature: the picture is not blank and differs from the floor."""

from __future__ import annotations

import numpy as np
import pytest

from darlei.analysis import render
from darlei.config import MorphologyConfig
from darlei.errors import ModelError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool


@pytest.fixture(scope="module")
def creature_xml() -> str:
    cfg = MorphologyConfig()
    return to_xml(initial_pool(cfg, 1, seed=3)[0], cfg)


def test_picture_shows_the_creature_not_the_empty_floor(creature_xml, tmp_path):
    w, h = 240, 180
    model, data = render.compile_picture(creature_xml, w, h)
    cam = render.framing_camera(model, data)
    with_creature = render.render_image(model, data, cam, w, h)
    assert with_creature.shape == (h, w, 3) and with_creature.dtype == np.uint8
    assert with_creature.std() > 10.0  # not one flat colour
    # The same camera, the creature moved 100 m away: only the floor and sky remain.
    data.qpos[0] += 100.0
    render.mujoco.mj_forward(model, data)
    empty = render.render_image(model, data, cam, w, h)
    changed = np.abs(with_creature.astype(int) - empty.astype(int)).max(axis=2) > 30
    assert changed.mean() > 0.03, f"only {changed.mean():.1%} of the pixels show the creature"
    # the creature is framed: the changed pixels lie around the centre of the image
    ys, xs = np.nonzero(changed)
    assert abs(xs.mean() - w / 2) < w / 4 and abs(ys.mean() - h / 2) < h / 4
    path = render.write_image(tmp_path / "c.png", with_creature)
    assert path.stat().st_size > 1000


def test_picture_of_an_mjcf_without_floor_gets_one():
    xml = """<mujoco><worldbody><body pos="0 0 0.3"><freejoint/>
      <geom type="sphere" size="0.1" rgba="1 0.4 0 1"/></body></worldbody></mujoco>"""
    img = render.picture(xml, 160, 120)
    assert img.shape == (120, 160, 3) and img.std() > 10.0


def test_bad_mjcf_is_a_model_error():
    with pytest.raises(ModelError, match="does not parse"):
        render.picture("<mujoco><worldbody><body>", 64, 48)


def test_gl_choice_respects_the_user_and_the_display():
    from darlei.analysis import gl
    from darlei.analysis.offscreen import backend
    from darlei.errors import ConfigError

    assert gl.default_gl({"DISPLAY": ":0"}) is None
    gl.check_env({"MUJOCO_GL": "egl"})
    with pytest.raises(ConfigError, match="not a MuJoCo GL backend"):
        gl.check_env({"MUJOCO_GL": "bogus"})
    assert backend() in ("osmesa", "egl", "glfw")
    assert gl.default_gl({}) in ("egl", "osmesa")


def test_rendering_works_when_mujoco_was_imported_without_mujoco_gl(creature_xml, tmp_path):
    """The offscreen context is made at call time, so import order does not matter."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    xml_file = tmp_path / "c.xml"
    xml_file.write_text(creature_xml)
    code = ("import mujoco, sys\n"  # mujoco first: it picks GLFW, unusable without a display
            "from darlei.analysis import render\n"
            "img = render.picture(open(sys.argv[1]).read(), 96, 72)\n"
            "assert img.std() > 10, img.std()\n")
    subprocess.run([sys.executable, "-c", code, str(xml_file)], env=env, check=True,
                   timeout=120)
