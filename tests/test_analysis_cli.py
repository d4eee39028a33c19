"""`darlei render` and `darlei report` through the real command line."""

from __future__ import annotations

import imageio.v3 as iio
import pytest

from darlei.cli import main
from darlei.config import MorphologyConfig
from darlei.morphology.sample import initial_pool
from tests.render_support import needs_gl


@pytest.fixture(scope="module")
def genome_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("g") / "creature.json"
    path.write_text(initial_pool(MorphologyConfig(), 1, seed=2)[0].to_json())
    return path


@needs_gl
def test_render_a_genome_to_png(genome_file, tmp_path):
    out = tmp_path / "pic.png"
    assert main(["render", str(genome_file), "--out", str(out), "--width", "160",
                 "--height", "120"]) == 0
    img = iio.imread(out)
    assert img.shape == (120, 160, 3) and img.std() > 10


def test_cli_errors_are_one_line(genome_file, tmp_path, capsys):
    assert main(["render", str(genome_file)]) == 2
    assert "--out FILE.png" in capsys.readouterr().err
    assert main(["render", str(genome_file), "--video", str(tmp_path / "v.mp4")]) == 2
    assert "run directory" in capsys.readouterr().err
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not a run directory" in capsys.readouterr().err
