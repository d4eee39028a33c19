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


def test_bench_networks_side_by_side(capsys, tmp_path):
    """--networks mlp,limbs: both train the same body and budget in turns; the report gives
    each one's throughput, its ratio to the first, its size and its measured work."""
    out = tmp_path / "networks.json"
    assert main(["bench", "train", "--networks", "mlp,limbs", "--steps", "2048", "--repeats",
                 "2", "--set", "task.num_envs=32", "--json", "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report == json.loads(out.read_text())
    rows = report["networks"]
    assert set(rows) == {"mlp", "limbs"} and report["ratio_to_first"]["mlp"] == 1.0
    for row in rows.values():
        assert len(row["env_steps_per_s_rounds"]) == 2 and row["parameters"] > 0
        assert row["macs_per_env_step"] == row["forward_macs_per_sample"] * (1 + 3 * 4)
    assert rows["limbs"]["options"]["mixer"] in ("tree", "attention")
    assert report["ratio_to_first"]["limbs"] == pytest.approx(
        rows["limbs"]["env_steps_per_s"] / rows["mlp"]["env_steps_per_s"])


def test_bench_networks_needs_two_different_ones(capsys):
    assert main(["bench", "train", "--networks", "mlp"]) == 2
    assert "--networks needs two or more different networks" in capsys.readouterr().err
