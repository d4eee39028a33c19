"""`darlei report` and `darlei render` through the real command line, with and without OpenGL.

Without a working backend the report is still written (figures, tables, a note saying why the
pictures are missing and one printed line on how to get them, exit 0) and `darlei render` is
one line and exit status 2. The backend choice is kept per process, so those cases run the
command in a subprocess with the environment that forces them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import pytest

from darlei.cli import main
from tests.analysis_population import write_run
from tests.render_support import NO_DISPLAY, env, needs_gl


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return write_run(tmp_path_factory.mktemp("run"))


def darlei(args: list[str], **environ: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "darlei", *args], env=env(**environ),
                          capture_output=True, text=True, timeout=300)


@needs_gl
def test_report_with_egl_draws_every_agent(run_dir, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(run_dir), "--out", str(out)]) == 0
    assert "pictures left out" not in capsys.readouterr().err
    text = (out / "index.html").read_text()
    assert 'id="pictures-note"' not in text
    for i in "abcdefghjk":
        image = iio.imread(out / "thumbs" / f"{i}.png")
        assert image.shape == (240, 320, 3) and image.std() > 10
        assert f'src="thumbs/{i}.png"' in text


@pytest.mark.parametrize("environ", [
    {"DARLEI_GL_BACKENDS": "glfw", "DISPLAY": NO_DISPLAY},  # no backend works
    {"MUJOCO_GL": "bogus"},  # `import mujoco` itself would raise
], ids=["none-works", "bad-mujoco-gl"])
def test_report_without_gl_writes_figures_and_tables_and_says_how(run_dir, tmp_path, environ):
    out = tmp_path / "report"
    proc = darlei(["report", str(run_dir), "--out", str(out), "--videos", "2"], **environ)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("darlei: pictures left out: "), proc.stderr
    assert "MUJOCO_GL" in lines[0] and "Traceback" not in proc.stderr
    assert proc.stdout.strip() == f"report: {out / 'index.html'}"
    text = (out / "index.html").read_text()
    assert 'id="pictures-note"' in text and "Pictures and videos are left out." in text
    for stem in ("cycles", "lineages", "generations", "diversity"):
        assert (out / "figures" / f"{stem}.png").is_file()
    for section in ("Generations", "Best agents", "Failed and unfinished agents", "Family tree"):
        assert f"<h2>{section}</h2>" in text
    assert not (out / "thumbs").exists() and not (out / "videos").exists()


@pytest.mark.parametrize(("environ", "start"), [
    ({"DARLEI_GL_BACKENDS": "glfw", "DISPLAY": NO_DISPLAY},
     "darlei: error: no OpenGL backend works here (tried glfw: "),
    ({"MUJOCO_GL": "glfw", "DISPLAY": NO_DISPLAY},
     "darlei: error: MUJOCO_GL=glfw does not work here"),
    ({"MUJOCO_GL": "bogus"}, "darlei: error: MUJOCO_GL='bogus' is not a MuJoCo GL backend"),
], ids=["none-works", "users-fails", "bad-mujoco-gl"])
def test_render_without_gl_is_one_line_and_status_2(run_dir, tmp_path, environ, start):
    proc = darlei(["render", str(run_dir), "--agent", "a", "--out", str(tmp_path / "a.png")],
                  **environ)
    assert proc.returncode == 2
    assert proc.stderr.startswith(start) and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "a.png").exists()


@needs_gl
def test_render_an_agent_of_a_run(run_dir, tmp_path):
    out = tmp_path / "g.png"
    assert main(["render", str(run_dir), "--agent", "g", "--out", str(out), "--width", "160",
                 "--height", "120"]) == 0
    assert iio.imread(out).shape == (120, 160, 3)
    assert main(["render", str(run_dir), "--agent", "nobody", "--out", str(out)]) == 2
