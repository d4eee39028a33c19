"""`darlei bench train` plumbing: a tiny budget gives a complete report (marked slow: it trains)."""

import json

import pytest

from darlei.bench.train import bench_config
from darlei.cli import main


def test_bench_config_sizes_window_and_budget():
    c = bench_config(steps=300_000, envs=256, horizon=32, seed=4)
    assert (c.task.num_envs, c.ppo.horizon, c.train.total_steps, c.seed) == (256, 32, 300_000, 4)
    assert c.train.fitness_window == 75_000
    assert bench_config(steps=10_000_000, envs=256, horizon=32, seed=0).train.fitness_window == 100_000


def test_bench_rejects_unknown_vec_env(capsys):
    assert main(["bench", "train", "--vec-env", "threads"]) == 2
    assert "--vec-env must be" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_train_tiny_report(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "r.json"
    code = main(["bench", "train", "--json", "--steps", "256", "--envs", "8", "--horizon", "16",
                 "--vec-env", "dummy", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads(captured.out)
    assert report == json.loads(out.read_text())
    assert report["ours"]["env_steps"] == report["sb3"]["env_steps"] == 256
    assert report["steps_per_s_ratio"] > 0 and report["sb3"]["vec_env"] == "dummy"
    for key in ("fitness", "forward_speed", "other_fraction", "sim_fraction"):
        assert key in report["ours"]
