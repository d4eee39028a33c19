"""A store written by darlei before extensions had their own configs (tests/data/store_0.1: a
smoke evolution on the variable world with fitness sharing, written by the version that stored
`task.terrain_length` and `evolution.sharing_radius`) opens, reports and resumes.

The store is as an engine killed during its last training leaves it: that agent's row is set
back to 'running' here, so a resume must train it with this version.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from darlei.cli import main
from darlei.store.db import Store

DATA = Path(__file__).parent / "data" / "store_0.1"
LAST = "c00003"
COMMAND = ["--preset", "smoke", "--set", "task.world=variable", "--set",
           "task.terrain_instances=2", "--set", "task.terrain_length=30", "--set",
           "evolution.selection=fitness_sharing", "--set", "evolution.sharing_radius=2.5",
           "--set", "evolution.population=3", "--set", "evolution.tournaments_per_generation=1",
           "--set", "evolution.generations=1", "--set", "train.total_steps=2048", "--set",
           "train.fitness_window=1024", "--set", "task.num_envs=32", "--set", "ppo.horizon=16",
           "--set", "ppo.minibatch_size=512", "--set", "evolution.workers=1"]
"""The command line that made it, as that version spelled it."""


@pytest.fixture()
def old_run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(DATA, run)
    with sqlite3.connect(run / "population.sqlite") as conn:
        conn.execute("UPDATE agents SET status='running', fitness=NULL, \"order\"=NULL "
                     "WHERE id=?", (LAST,))
    return run


def test_the_old_config_reads_with_its_knobs_moved(old_run: Path) -> None:
    with Store.open(old_run, readonly=True) as store:
        config = store.config()
        agents = store.agents()
    assert config.task.world == "variable"
    assert config.task.world_options.terrain_length == 30.0
    assert config.task.world_options.terrain_instances == 2
    assert config.evolution.selection_options.radius == 2.5
    assert sum(a.status == "done" for a in agents) == 3


def test_status_and_report_of_the_old_store(old_run: Path, tmp_path: Path, capsys) -> None:
    assert main(["status", str(old_run)]) == 0
    assert main(["report", str(old_run), "--out", str(tmp_path / "report"),
                 "--no-thumbnails"]) == 0
    assert (tmp_path / "report" / "index.html").is_file()
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.slow
def test_the_old_run_resumes_with_its_own_command_line(old_run: Path, capsys) -> None:
    assert main(["evolve", "--run-dir", str(old_run), *COMMAND, "--resume", "--json"]) == 0
    with Store.open(old_run, readonly=True) as store:
        last = store.agent(LAST)
    assert last.status == "done" and last.fitness is not None
