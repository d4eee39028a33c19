"""docs/plugins.md's plugin package, built from the page's own code blocks (so the docs and this
test cannot drift), pip-installed, and every entry used: the measures, their knob check and
needs_eval, the selection strategy's knob, and a smoke training in the world."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests import plugin_support

DOC = Path(__file__).resolve().parent.parent / "docs" / "plugins.md"
QUADRUPED = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"
BLOCK = re.compile(r"```(?:python|toml)\n# (\S+)\n(.*?)```", re.S)
SMOKE = ["--preset", "smoke", "--steps", "2048", "--num-envs", "32", "--set", "ppo.horizon=16",
         "--set", "ppo.minibatch_size=512", "--set", "train.fitness_window=1024"]


def files_of_the_docs() -> dict[str, str]:
    """{path: text} of the code blocks of docs/plugins.md that start with '# <path>'."""
    return {path: text for path, text in BLOCK.findall(DOC.read_text())}


def darlei(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "darlei", *args], capture_output=True,
                          text=True, timeout=600)


def one_line(out: subprocess.CompletedProcess) -> str:
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    return lines[0]


@pytest.fixture(scope="module")
def speedy(tmp_path_factory):
    """The docs' package written out and installed for the module's tests."""
    root = tmp_path_factory.mktemp("docs") / "darlei-speedy"
    for path, text in files_of_the_docs().items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text(text)
    with plugin_support.installed(root, "darlei-speedy", tmp_path_factory.mktemp("plugin")):
        yield


def test_the_docs_hold_the_whole_package():
    assert sorted(files_of_the_docs()) == [
        "darlei_speedy/__init__.py", "darlei_speedy/measures.py", "darlei_speedy/pillars.py",
        "darlei_speedy/pillars_world.py", "darlei_speedy/selection.py", "pyproject.toml"]


def test_every_entry_is_listed_with_its_package(speedy):
    out = darlei("config", "--list")
    assert out.returncode == 0, out.stderr
    for name in ("weighted_speed", "eval_speed_per_step", "by_rank", "pillars"):
        line = next(x for x in out.stdout.splitlines() if x.strip().startswith(name))
        assert "(from darlei-speedy)" in line


def test_a_plain_value_error_in_a_knob_check_is_one_line(speedy):
    out = darlei("config", "--set", "train.fitness=weighted_speed",
                 "--set", "train.weighted_speed.weight=-1")
    assert one_line(out) == (
        "darlei: error: train.weighted_speed: weight must be > 0, got -1.0 (the knob check of "
        "the fitness measure 'weighted_speed', from darlei-speedy)")
    out = darlei("config", "--set", "evolution.selection=by_rank",
                 "--set", "evolution.by_rank.rank=-1")
    assert one_line(out) == "darlei: error: evolution.by_rank.rank must be >= 0, got -1"


def test_a_measure_of_the_evaluation_needs_one_and_names_the_others(speedy):
    out = darlei("config", "--set", "train.fitness=eval_speed_per_step")
    line = one_line(out)
    assert "'eval_speed_per_step' measures the deterministic evaluation, and " \
           "train.eval_episodes is 0: set it > 0" in line
    assert "weighted_speed" in line and "mean_reward" in line and "eval_speed," not in line
    out = darlei("config", "--set", "train.fitness=eval_speed_per_step",
                 "--set", "train.eval_episodes=2")
    assert out.returncode == 0, out.stderr


def test_the_measure_scores_a_training_in_the_plugin_world(speedy, tmp_path):
    out = darlei("train", str(QUADRUPED), "--out", str(tmp_path / "t"), *SMOKE,
                 "--set", "task.world=pillars", "--set", "task.pillars.count=2",
                 "--set", "train.fitness=weighted_speed",
                 "--set", "train.weighted_speed.weight=3", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["fitness_key"] == "weighted_speed"
    assert result["fitness"] == pytest.approx(3 * result["forward_speed"], rel=1e-6)
