"""`darlei bench sim` end to end, tiny (the figures themselves are measured by the benchmark)."""

from __future__ import annotations

import json

import pytest

from darlei.cli import main
from darlei.cli.sim import parse_counts
from darlei.errors import ConfigError

KEYS = {"env_steps_per_s", "ceiling_env_steps_per_s", "frac_of_ceiling", "peer_env_steps_per_s",
        "speedup_vs_peer"}


def test_bench_sim_json(capsys, tmp_path):
    pytest.importorskip("gymnasium")
    out = tmp_path / "sim.json"
    code = main(["bench", "sim", "--envs", "4,8", "--seconds", "0.05", "--peer-envs", "2",
                 "--json", "-o", str(out)])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert [r["num_envs"] for r in result["rows"]] == [4, 8]
    for row in result["rows"]:
        assert row.keys() >= KEYS and all(row[k] > 0 for k in KEYS)
        assert row["frac_of_ceiling"] == pytest.approx(
            row["env_steps_per_s"] / row["ceiling_env_steps_per_s"])
        # the simulator call is part of the step, and the split multiplies back to the whole
        assert 0 < row["physics_share"] < 1
        assert row["physics_frac_of_ceiling"] * row["physics_share"] == pytest.approx(
            row["frac_of_ceiling"])
        # bare MuJoCo measured on every core at once, on the same work
        assert row["parallel_ceiling_env_steps_per_s"] > 0 and row["parallel_scaling"] > 0
        assert row["frac_of_parallel_ceiling"] == pytest.approx(
            row["env_steps_per_s"] / row["parallel_ceiling_env_steps_per_s"])
    assert json.loads(out.read_text()) == result


def test_bench_sim_repeats_give_the_median_run_and_the_spread(capsys):
    pytest.importorskip("gymnasium")
    code = main(["bench", "sim", "--envs", "4,8", "--seconds", "0.05", "--peer-envs", "2",
                 "--repeats", "3", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["repeats"] == 3
    for row in result["rows"]:
        runs = row["frac_of_ceiling_runs"]
        assert len(runs) == 3 and len(row["cpu_frac_of_ceiling_runs"]) == 3
        assert len(row["frac_of_parallel_ceiling_runs"]) == 3
        assert row["frac_of_ceiling"] == pytest.approx(sorted(runs)[1])
        assert row["frac_of_ceiling"] == pytest.approx(
            row["env_steps_per_s"] / row["ceiling_env_steps_per_s"])
    assert main(["bench", "sim", "--repeats", "0"]) == 2
    assert "--repeats" in capsys.readouterr().err


def test_bench_sim_rejects_bad_counts(capsys):
    assert main(["bench", "sim", "--envs", "4,x"]) == 2
    assert "--envs" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        parse_counts("0")


def test_both_ceilings_step_the_same_work():
    """One core's ceiling and the all-core one run the same bare MuJoCo work: the all-core
    rate is a few times one core's (never above cores x it by much, never far below one core)."""
    from darlei.bench.sim import ceiling, ceiling_work, cores, parallel_ceiling
    from darlei.config import TaskConfig
    from darlei.tasks.body import quadruped_xml
    from darlei.tasks.locomotion import LocomotionTask

    task = LocomotionTask(quadruped_xml(), TaskConfig(num_envs=8), 0)
    try:
        task.reset()
        work = ceiling_work(task)
        assert work[0].shape[0] == 8 and work[1].shape == (8, task.act_dim)
        one = ceiling(task, work, 0.2)[0] / cores()
        every = parallel_ceiling(task, work, 0.2)
    finally:
        task.close()
    assert 0.5 * one < every < 1.5 * cores() * one
