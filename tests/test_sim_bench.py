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
