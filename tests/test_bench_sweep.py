"""`darlei sweep envs|radius`: settings, the results file, and real (slow) sweeps."""

from __future__ import annotations

import json

import pytest

from darlei.bench import sweep
from darlei.cli import main
from darlei.errors import ConfigError


def test_sweep_refusals_are_one_line(tmp_path, capsys):
    assert main(["sweep", "envs", "--envs", "64,128", "--horizons", "16,16",
                 "--out", str(tmp_path / "s")]) == 2
    assert "constant" in capsys.readouterr().err
    assert main(["sweep", "envs", "--envs", "64,x", "--horizons", "16,8"]) == 2
    assert "--envs must be comma-separated integers" in capsys.readouterr().err


def test_sweep_settings_and_results_file(tmp_path):
    pairs = sweep.ENV_SWEEPS["paper"]
    assert [(s.sets["task.num_envs"], s.sets["ppo.horizon"]) for s in sweep.env_settings(pairs)] \
        == [(2048, 64), (4096, 32), (8192, 16), (16384, 8)]
    assert all(n * h == 131072 for n, h in pairs)
    assert all(len({n * h for n, h in p}) == 1 for p in sweep.ENV_SWEEPS.values())
    radius = sweep.radius_settings(sweep.RADII)
    assert [s.value for s in radius] == [1.0, 2.0, 5.0]
    assert all(s.sets["task.collisions"] is True for s in radius)
    with pytest.raises(ConfigError):
        sweep.radius_settings([0.0])
    # a crash can leave half a line: it is skipped, the rows before it are kept
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps({"setting": "a", "creature": "x"}) + "\n{\"setting\": \"b\", ")
    assert sweep.read_results(path) == [{"setting": "a", "creature": "x"}]


@pytest.mark.slow
def test_sweep_envs_trains_and_plots(tmp_path):
    out = tmp_path / "sweep"
    args = ["sweep", "envs", "--preset", "smoke", "--envs", "64,128", "--horizons", "16,8",
            "--steps", "4096", "--creatures", "1", "--out", str(out)]
    assert main(args) == 0
    rows = sweep.read_results(out / "results.jsonl")
    assert [r["num_envs"] for r in rows] == [64, 128]
    assert all(r["fitness"] is not None and r["train_wall_s"] > 0 for r in rows)
    assert (out / "sweep.png").is_file() and (out / "sweep.svg").is_file()
    assert main(args) == 0  # a rerun skips what is done
    assert len(sweep.read_results(out / "results.jsonl")) == 2


@pytest.mark.slow
def test_sweep_radius_with_collisions(tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "radius", "--preset", "smoke", "--radii", "1,5", "--steps", "4096",
                 "--creatures", "1", "--out", str(out)]) == 0
    rows = sweep.read_results(out / "results.jsonl")
    assert [(r["env_radius"], r["collisions"]) for r in rows] == [(1.0, True), (5.0, True)]
