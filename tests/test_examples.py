"""The examples/ ladder, each script run end to end with --small in a subprocess, as a user
would run it: exit 0 and the files it promises. The picture-making one skips without OpenGL;
the world plugin is pip-installed from a copy for its script and uninstalled after. The
evolutions (03, 05, 06: half a minute each on 2 cores) are marked slow."""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests import plugin_support
from tests.render_support import needs_gl

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def example(script: str, tmp_path: Path, *args: str) -> str:
    """Run examples/`script` --small --out tmp_path/out from tmp_path; its stdout."""
    done = subprocess.run([sys.executable, str(EXAMPLES / script), "--small",
                           "--out", str(tmp_path / "out"), *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    return done.stdout


def test_the_ladder_is_numbered_and_documented() -> None:
    scripts = sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert [s[:2] for s in scripts] == ["01", "02", "03", "04", "05", "06", "07", "08"]
    assert (EXAMPLES / "04_world_plugin" / "pyproject.toml").is_file()
    doc = (EXAMPLES.parent / "docs" / "examples.md").read_text()
    for script in scripts:
        assert script in doc
        head = (EXAMPLES / script).read_text().split('"""')[1]
        assert f"python examples/{script}" in head  # the docstring says how to run it


@needs_gl
def test_01_samples_and_draws(tmp_path) -> None:
    out = example("01_sample_and_render.py", tmp_path)
    assert out.count(" limbs, ") == 3
    assert len(list((tmp_path / "out").glob("*.png"))) == 3
    assert len(list((tmp_path / "out").glob("*.json"))) == 3


def test_02_trains_and_plots_the_curve(tmp_path) -> None:
    out = example("02_train_one_body.py", tmp_path)
    assert "fitness " in out and "after 2048 env steps" in out
    for name in ("curve.png", "curve.json", "checkpoint.pt", "model.xml", "result.json"):
        assert (tmp_path / "out" / name).is_file(), name


@pytest.mark.slow
def test_03_evolves_by_its_own_fitness_measure(tmp_path) -> None:
    out = example("03_evolve_with_a_fitness_measure.py", tmp_path)
    assert "SteadySpeedConfig(speed_weight=1.0, length_weight=0.005)" in out
    assert "finished: 4 of 4 agents (4 done)" in out
    assert out.count(" = speed ") == 3  # the three best
    assert (tmp_path / "out" / "run" / "population.sqlite").is_file()
    again = example("03_evolve_with_a_fitness_measure.py", tmp_path)  # reopens, trains none
    assert "nothing left to train" in again


def test_04_without_the_plugin_says_so(tmp_path) -> None:
    if importlib.util.find_spec("darlei_hurdles") is not None:
        pytest.skip("darlei-hurdles is installed here")
    done = subprocess.run([sys.executable, str(EXAMPLES / "04_use_the_plugin.py"), "--small",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0
    assert "pip install ./examples/04_world_plugin" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.fixture()
def hurdles(tmp_path):
    """The plugin installed from a copy (no build files in examples/), uninstalled after."""
    with plugin_support.installed(EXAMPLES / "04_world_plugin", "darlei-hurdles", tmp_path):
        yield


def test_04_trains_in_the_plugin_world(hurdles, tmp_path) -> None:
    out = example("04_use_the_plugin.py", tmp_path, "--count", "2")
    assert "world 'hurdles' from darlei-hurdles" in out
    assert "HurdlesConfig(count=2, spacing=1.5, height=0.05)" in out
    assert (tmp_path / "out" / "checkpoint.pt").is_file()
    bad = subprocess.run([sys.executable, "-m", "darlei", "config", "--set", "task.world=hurdles",
                          "--set", "task.hurdles.height=0"], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 2 and "task.hurdles.height must be > 0" in bad.stderr


@pytest.mark.slow
def test_05_evolves_with_its_own_strategy(tmp_path) -> None:
    out = example("05_selection_strategy.py", tmp_path, "--temperature", "0.1")
    assert "selection: BoltzmannConfig(temperature=0.1)" in out
    assert "c00003 (fitness " in out and "best: " in out


@pytest.mark.slow
def test_06_analyses_a_run_it_made(tmp_path) -> None:
    out = example("06_analyse_a_run.py", tmp_path)
    assert "lineage of the best:" in out
    assert (tmp_path / "out" / "fitness.png").is_file()
    rows = (tmp_path / "out" / "agents.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and rows[0].startswith("id,")
    again = example("06_analyse_a_run.py", tmp_path, "--run", str(tmp_path / "out" / "run"))
    assert "finished: 4 of 4 agents" in again


def test_07_trains_with_stable_baselines3(tmp_path) -> None:
    out = example("07_train_with_another_learner.py", tmp_path)
    assert "env_steps 256" in out and "mean_reward" in out
    assert (tmp_path / "out" / "model.zip").is_file()


@pytest.mark.slow
def test_08_trains_one_brain_and_drives_an_unseen_body(tmp_path) -> None:
    out = example("08_one_brain_many_bodies.py", tmp_path)
    assert "training bodies:" in out and out.count("trained on ") == 2
    assert out.count("unseen     ") == 1 and "from the brain" in out and "from scratch" in out
    assert (tmp_path / "out" / "brain" / "checkpoint.pt").is_file()


def _distribution(requirement: str) -> str:
    return re.split(r"[<>=!\[ ;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_each_example_runs_after_the_install_the_docs_give() -> None:
    """The third-party modules each script imports (and pandas, which `Run.dataframe` in 06
    imports) come with the README's install, or the script's item in docs/examples.md names
    the extras that bring them (darlei's installed metadata says which is which)."""
    base, extras = set(), {}
    for requirement in importlib.metadata.requires("darlei"):
        extra = re.search(r"extra == \"([a-z]+)\"", requirement)
        if extra is None:
            base.add(_distribution(requirement))
        else:
            extras.setdefault(extra.group(1), set()).add(_distribution(requirement))
    assert "pip install torch==2.13.0 -e .\n" in (EXAMPLES.parent / "README.md").read_text()
    items = re.split(r"\n(?=\d+\. )|\n\n", (EXAMPLES.parent / "docs" / "examples.md").read_text())
    owners = importlib.metadata.packages_distributions()
    for script in sorted(EXAMPLES.glob("[0-9][0-9]_*.py")):
        tree = ast.parse(script.read_text())
        modules = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                   for a in n.names}
        modules |= {n.module.split(".")[0] for n in ast.walk(tree)
                    if isinstance(n, ast.ImportFrom) and n.module and n.level == 0}
        needed = {_distribution(owners[m][0]) for m in modules if m in owners} - {"darlei"}
        if script.name.startswith("06"):
            needed.add("pandas")
        item = next(i for i in items if script.name in i)
        named = {d for group in re.findall(r"\.\[([a-z,]+)\]", item)
                 for e in group.split(",") for d in extras[e]}
        assert needed - base <= named, (script.name, needed - base - named)
