"""A plugin from another package: tests/data/darlei_ridge, pip-installed into this venv, adds a
world through the `darlei.worlds` entry point group; its second entry point fails to import.
The world is selected with `--set` and trained at a smoke budget; the broken plugin is named in
one line and breaks nothing else."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests import plugin_support

PLUGIN = Path(__file__).parent / "data" / "darlei_ridge"
SMOKE = ["--preset", "smoke", "--steps", "2048", "--num-envs", "32", "--set", "ppo.horizon=16",
         "--set", "ppo.minibatch_size=512", "--set", "train.fitness_window=1024"]


def darlei(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "darlei", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The plugin installed for the module's tests, uninstalled after."""
    with plugin_support.installed(PLUGIN, "darlei-ridge", tmp_path_factory.mktemp("plugin")):
        yield


def test_the_plugin_world_is_listed_with_its_source(installed) -> None:
    out = darlei("config", "--list")
    assert out.returncode == 0, out.stderr
    ridge = next(line for line in out.stdout.splitlines() if line.strip().startswith("ridge"))
    assert "[RidgeConfig]" in ridge and "(from darlei-ridge)" in ridge
    assert "! broken = darlei_ridge.broken: failed to load: ModuleNotFoundError" in out.stdout
    warnings = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(warnings) == 1 and "'broken'" in warnings[0] and "left out" in warnings[0]


def test_the_plugin_world_trains_from_set(installed, tmp_path) -> None:
    model = Path(__file__).parent.parent / "darlei" / "assets" / "quadruped.xml"
    out = darlei("train", str(model), "--out", str(tmp_path / "t"), *SMOKE,
                 "--set", "task.world=ridge", "--set", "task.ridge.distance=1.5", "--json")
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr
    stored = (tmp_path / "t" / "model.xml").read_text()
    assert "<mujoco" in stored
    bad = darlei("config", "--set", "task.world=ridge", "--set", "task.ridge.distance=-1")
    assert bad.returncode == 2 and "task.ridge.distance must be > 0" in bad.stderr


def test_a_name_from_the_broken_plugin_says_why(installed) -> None:
    out = darlei("config", "--set", "task.world=broken")
    assert out.returncode == 2
    last = out.stderr.strip().splitlines()[-1]
    assert "task.world must be one of" in last and "darlei_ridge.broken failed to load" in last
    assert "Traceback" not in out.stderr
