"""`darlei bench train` plumbing: a tiny budget gives a complete report (marked slow: it trains)."""

import json

import pytest

from darlei.bench.train import bench_config, chunk_targets
from darlei.cli import main


def test_bench_config_sizes_window_and_budget():
    c = bench_config(steps=300_000, envs=256, horizon=32, seed=4)
    assert (c.task.num_envs, c.ppo.horizon, c.train.total_steps, c.seed) == (256, 32, 300_000, 4)
    assert c.train.fitness_window == 75_000
    assert bench_config(steps=10_000_000, envs=256, horizon=32, seed=0).train.fitness_window == 100_000


def test_training_chunks_are_whole_updates_ending_where_one_run_stops():
    assert chunk_targets(300_000, 8192, 8) == [40960, 81920, 114688, 155648, 196608, 229376,
                                               270336, 303104]  # 37 updates, like one run
    assert chunk_targets(256, 128, 8) == [128, 256]  # fewer updates than chunks: no repeats
    assert chunk_targets(1, 128, 8) == [128]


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
    assert report["parts"]["rollouts"] == 2  # one after each of the two chunks of 128 steps
    assert report["fraction_of_limit"] > 0
