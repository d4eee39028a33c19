"""`darlei evolve --resume` with the run's own command line, and checks before anything is written.

The CLI cases use a real store (`Store.create`, no training). An accepted resume is shown to get
past every check by holding the run's engine lock: the engine then refuses with "another
engine", which it only reaches once the command line has been accepted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.cli import main
from darlei.cli.common import parse_ints
from darlei.cli.evolve import named_paths, parse_gpus, resume_conflict
from darlei.errors import ConfigError
from darlei.evolution.engine import EXECUTION_FIELDS
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store

EXECUTION = {f"evolution.{n}" for n in EXECUTION_FIELDS}


# -- the pure pieces ----------------------------------------------------------------------------

def test_resume_conflict_names_the_field_and_both_values():
    stored = cfg.override(cfg.preset("smoke"), ["seed=5"])
    assert resume_conflict(stored, stored, EXECUTION) is None
    assert resume_conflict(stored, cfg.override(stored, ["seed=6"]), EXECUTION) \
        == "--resume: seed is 5 in the stored run, 6 given"
    assert resume_conflict(stored, cfg.override(stored, ["task.backend=warp"]), EXECUTION) \
        == "--resume: task.backend is cpu in the stored run, warp given"
    assert resume_conflict(stored, cfg.preset("demo"), EXECUTION) \
        == "--resume: seed is 5 in the stored run, 0 given"


def test_resume_conflict_lets_execution_fields_change():
    stored = cfg.preset("smoke")
    moved = cfg.override(stored, ["evolution.workers=7", "evolution.gpus=[1]",
                                  "evolution.workers_per_gpu=3", "evolution.max_retries=9",
                                  "evolution.job_timeout_s=60"])
    assert resume_conflict(stored, moved, EXECUTION) is None
    assert resume_conflict(stored, moved) is not None  # only because they are ignored
    assert resume_conflict(stored, cfg.override(moved, ["evolution.population=5"]), EXECUTION) \
        == "--resume: evolution.population is 4 in the stored run, 5 given"


def test_named_paths(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("ppo:\n  horizon: 8\nevolution:\n  workers: 3\n")
    assert named_paths(["task.num_envs=4", "seed=1"], path,
                       {"seed": None, "evolution__gpus": (), "task__backend": None}) \
        == {"task.num_envs", "seed", "ppo", "ppo.horizon", "evolution", "evolution.workers",
            "evolution.gpus"}


def test_one_parser_of_integer_lists():
    assert parse_ints("256, 1024,4096", "--envs", low=1) == (256, 1024, 4096)
    assert parse_gpus("0,1") == (0, 1) and parse_gpus("") == () and parse_gpus(None) is None
    for text, kw, message in [("4,x", {}, "--envs must be comma-separated integers"),
                              ("", {}, "--envs needs at least one value"),
                              ("0", {"low": 1}, "--envs values must be >= 1"),
                              ("1,1", {"distinct": True}, "--envs values must be distinct")]:
        with pytest.raises(ConfigError, match=message):
            parse_ints(text, "--envs", **kw)
    with pytest.raises(ConfigError, match="--gpus values must be distinct"):
        parse_gpus("0,0")


# -- the command line ---------------------------------------------------------------------------

SMOKE = ["--preset", "smoke", "--seed", "5"]


@pytest.fixture
def stored_run(tmp_path: Path) -> Path:
    """A run directory whose store holds `--preset smoke --seed 5` (nothing trained)."""
    run = tmp_path / "run"
    Store.create(run, cfg.override(cfg.preset("smoke"), ["seed=5"])).close()
    return run


def evolve(run: Path, *args: str) -> list[str]:
    return ["evolve", "--run-dir", str(run), "--json", *args]


@pytest.mark.parametrize("args, message", [
    (["--preset", "smoke", "--seed", "6"], "seed is 5 in the stored run, 6 given"),
    (["--seed", "6"], "seed is 5 in the stored run, 6 given"),
    (["--preset", "demo", "--seed", "5"], "task.num_envs is 64 in the stored run, 256 given"),
    (["--preset", "smoke"], "seed is 5 in the stored run, 0 given"),
    (["--set", "ppo.horizon=8"], "ppo.horizon is 16 in the stored run, 8 given"),
    ([*SMOKE, "--backend", "warp"], "task.backend is cpu in the stored run, warp given"),
    ([*SMOKE, "--set", "evolution.population=9"],
     "evolution.population is 4 in the stored run, 9 given"),
])
def test_a_differing_value_is_refused_by_name(stored_run, capsys, args, message):
    assert main(evolve(stored_run, *args, "--resume")) == 2
    assert capsys.readouterr().err == f"darlei: error: --resume: {message}\n"
    assert not RunLayout(stored_run).lock.exists()  # refused before the engine started
    with Store.open(stored_run, readonly=True) as store:
        assert store.count() == 0 and store.config().seed == 5


def test_a_differing_config_file_is_refused(stored_run, tmp_path, capsys):
    path = tmp_path / "c.yaml"
    cfg.dump_yaml(cfg.override(cfg.preset("smoke"), ["seed=5", "task.env_radius=2"]), path)
    assert main(evolve(stored_run, "--config", str(path), "--resume")) == 2
    assert "task.env_radius is 5.0 in the stored run, 2.0 given" in capsys.readouterr().err


@pytest.mark.parametrize("args", [
    [],
    SMOKE,
    [*SMOKE, "--backend", "cpu", "--set", "ppo.horizon=16", "--set", "task.num_envs=64"],
    ["--seed", "5", "--set", "train.total_steps=16384"],
    [*SMOKE, "--workers", "1", "--set", "evolution.max_retries=5", "--gpus", ""],
    ["--config", "{stored}"],
])
def test_the_run_s_own_command_line_resumes(stored_run, capsys, args):
    """Accepted: the engine is reached, and it stops at the lock we hold."""
    args = [a.replace("{stored}", str(RunLayout(stored_run).config)) for a in args]
    with EngineLock(RunLayout(stored_run)):
        assert main(evolve(stored_run, *args, "--resume")) == 2
    err = capsys.readouterr().err
    assert "another engine is running" in err and "--resume:" not in err


def test_a_ray_run_resumed_without_an_executor_is_refused(stored_run, capsys):
    from darlei.store.records import AgentRecord

    with Store.open(stored_run) as store:
        store.add([AgentRecord(id="g0", created=0, generation=0, parent_id=None, mutation=None,
                               genome_json="{}", status="pending")])
        store.mark_running("g0", "ray:10.0.0.5/1f2e")
    assert main(evolve(stored_run, "--resume")) == 2
    err = capsys.readouterr().err
    assert err.startswith("darlei: error: this run trained on Ray (e.g. on ray:10.0.0.5/1f2e): "
                          "resume it with --executor ray") and "--executor local" in err
    assert not RunLayout(stored_run).lock.exists()  # refused before the engine started
    with EngineLock(RunLayout(stored_run)):  # named, local is accepted: the engine is reached
        assert main(evolve(stored_run, "--resume", "--executor", "local")) == 2
    assert "another engine is running" in capsys.readouterr().err


def test_resume_is_a_plain_flag(tmp_path, capsys):
    run = str(tmp_path / "none")
    assert main(["evolve", "--run-dir", run, "--resume", "true"]) == 2
    assert capsys.readouterr().err.strip() == (
        "darlei: error: --resume is a flag and takes no value: give --resume alone, "
        "without true")
    assert main(["evolve", "--run-dir", run, "--workers", "1", "1"]) == 2  # not a flag
    assert "is a flag" not in capsys.readouterr().err
    assert main(["evolve", "--help"]) == 0
    help_text = capsys.readouterr().out
    assert "--resume" in help_text and "<bool>" not in help_text.split("--help")[0]
    assert not (tmp_path / "none").exists()


def test_resume_without_a_run_is_refused(tmp_path, capsys):
    assert main(evolve(tmp_path / "none", *SMOKE, "--resume")) == 2
    assert "no run in" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize("args, message", [
    (["--set", "evolution.workers=0"], "evolution.workers must be >= 1, got 0"),
    (["--workers", "0"], "evolution.workers must be >= 1, got 0"),
    (["--workers-per-gpu", "0"], "evolution.workers_per_gpu must be >= 1, got 0"),
    (["--gpus", "0,x"], "--gpus must be comma-separated integers"),
    (["--backend", "gpu"], "task.backend must be one of cpu, warp, auto"),
    (["--seed", "-1"], "seed must be >= 0, got -1"),
    (["--preset", "smok"], "unknown preset 'smok'"),
])
def test_a_new_run_is_checked_before_anything_is_written(tmp_path, capsys, args, message):
    run = tmp_path / "run"
    assert main(evolve(run, *args)) == 2
    err = capsys.readouterr().err
    assert err.startswith("darlei: error: ") and message in err and err.count("\n") == 1
    assert not run.exists()


def test_gpus_need_cuda_here(tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert main(evolve(tmp_path / "run", "--gpus", "0")) == 2
    assert "torch sees no CUDA GPU" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_run_dir_that_is_a_file(tmp_path, capsys):
    path = tmp_path / "file"
    path.write_text("x")
    assert main(evolve(path, *SMOKE)) == 2
    assert "is a file, not a directory" in capsys.readouterr().err


@pytest.mark.slow
def test_same_command_plus_resume_finishes_a_real_run(tmp_path):
    """The issue's case: a smoke run, then the same line plus --resume (nothing left to do)."""
    run = tmp_path / "R"
    cmd = [sys.executable, "-m", "darlei", "evolve", *SMOKE, "--run-dir", str(run), "--json"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    assert json.loads(again.stdout)["counts"] == json.loads(first.stdout)["counts"]
    other = [sys.executable, "-m", "darlei", "evolve", "--preset", "smoke", "--seed", "6",
             "--run-dir", str(run), "--resume"]
    refused = subprocess.run(other, capture_output=True, text=True, timeout=600)
    assert refused.returncode == 2
    assert refused.stderr == "darlei: error: --resume: seed is 5 in the stored run, 6 given\n"
