"""Offscreen pictures draw the creature: not blank, different from the empty floor, framed."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from darlei.config import MorphologyConfig
from darlei.errors import ModelError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.render import pictures
from darlei.render.offscreen import Offscreen
from tests.render_support import env, needs_gl


@pytest.fixture(scope="module")
def creature_xml() -> str:
    cfg = MorphologyConfig()
    return to_xml(initial_pool(cfg, 1, seed=3)[0], cfg)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 30


@needs_gl
@pytest.mark.parametrize("look", [pictures.STILL, pictures.THUMBNAIL], ids=["still", "thumb"])
def test_picture_shows_the_creature_not_the_empty_floor(creature_xml, tmp_path, look):
    w, h = 240, 180
    model, data = pictures.compile_picture(creature_xml, w, h, look)
    cam = pictures.framing_camera(model, data)
    with_creature = pictures.render_image(model, data, cam, w, h, look)
    assert with_creature.shape == (h, w, 3) and with_creature.dtype == np.uint8
    assert with_creature.std() > 10.0  # not one flat colour
    # The same camera, the creature moved 100 m away: only the floor and sky remain.
    data.qpos[0] += 100.0
    mujoco.mj_forward(model, data)
    empty = pictures.render_image(model, data, cam, w, h, look)
    changed = _changed(with_creature, empty)
    assert changed.mean() > 0.03, f"only {changed.mean():.1%} of the pixels show the creature"
    # the creature is framed: the changed pixels lie around the centre of the image
    ys, xs = np.nonzero(changed)
    assert abs(xs.mean() - w / 2) < w / 4 and abs(ys.mean() - h / 2) < h / 4
    path = pictures.write_image(tmp_path / "c.png", with_creature)
    assert path.stat().st_size > 1000


@needs_gl
def test_one_context_draws_many_creatures_as_a_fresh_one_does(creature_xml):
    """Reusing the GL context (the thumbnails' speed) changes no pixel of any picture."""
    cfg = MorphologyConfig()
    xmls = [to_xml(g, cfg) for g in initial_pool(cfg, 3, seed=8)]
    look = pictures.THUMBNAIL
    with Offscreen(160, 120) as target:
        shared = [pictures.picture(x, 160, 120, look, target) for x in [*xmls, xmls[0]]]
    fresh = [pictures.picture(x, 160, 120, look) for x in xmls]
    for a, b in zip(shared, fresh, strict=False):
        assert np.array_equal(a, b)
    assert np.array_equal(shared[0], shared[-1])  # the first creature again, after the others
    assert _changed(shared[0], shared[1]).mean() > 0.01  # and they are different creatures


def _creature_mask(xml: str, look: pictures.Look) -> np.ndarray:
    """The pixels that change when the creature is moved out of the picture."""
    model, data = pictures.compile_picture(xml, 240, 180, look)
    cam = pictures.framing_camera(model, data)
    with Offscreen(240, 180) as target:
        seen = pictures.render_image(model, data, cam, 240, 180, look, target)
        data.qpos[0] += 100.0
        mujoco.mj_forward(model, data)
        return _changed(seen, pictures.render_image(model, data, cam, 240, 180, look, target))


@needs_gl
def test_the_thumbnail_look_shows_the_same_creature_and_shadow(creature_xml):
    """Smaller shadow map and textures, no reflection or anti-aliasing, a finite floor: the
    creature and its shadow cover the same pixels as in the full still."""
    still = _creature_mask(creature_xml, pictures.STILL)
    thumb = _creature_mask(creature_xml, pictures.THUMBNAIL)
    overlap = (still & thumb).sum() / (still | thumb).sum()
    assert still.mean() > 0.03 and overlap > 0.8, overlap


@needs_gl
def test_picture_of_an_mjcf_without_floor_gets_one():
    xml = """<mujoco><worldbody><body pos="0 0 0.3"><freejoint/>
      <geom type="sphere" size="0.1" rgba="1 0.4 0 1"/></body></worldbody></mujoco>"""
    img = pictures.picture(xml, 160, 120)
    assert img.shape == (120, 160, 3) and img.std() > 10.0


def test_decorating_adds_only_the_textures_it_uses(creature_xml):
    spec = pictures.decorate(creature_xml, 64, 48, pictures.THUMBNAIL)
    names = [t.name for t in spec.textures]
    assert "_darlei_grid" not in names  # the creature's floor has its own material
    assert "_darlei_sky" in names
    assert all(t.width <= 128 for t in spec.textures)


def test_bad_mjcf_is_a_model_error():
    with pytest.raises(ModelError, match="does not parse"):
        pictures.picture("<mujoco><worldbody><body>", 64, 48)


@needs_gl
def test_rendering_works_when_mujoco_was_imported_without_mujoco_gl(creature_xml, tmp_path):
    """The context is made at call time with the backend found, so import order does not matter."""
    xml_file = tmp_path / "c.xml"
    xml_file.write_text(creature_xml)
    code = ("import mujoco, sys\n"  # mujoco first: it picks GLFW, unusable without a display
            "from darlei.render import pictures\n"
            "img = pictures.picture(open(sys.argv[1]).read(), 96, 72)\n"
            "assert img.std() > 10, img.std()\n")
    subprocess.run([sys.executable, "-c", code, str(xml_file)], env=env(), check=True,
                   timeout=120)
