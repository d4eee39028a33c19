"""The population calibration (benchmarks/exp_population.py): a shorter budget read off a longer
training is the shorter training itself, and the spreads are computed as documented."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.contracts.job import make_job
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import sample_genome
from darlei.rl.train import train
from darlei.seeding import rng
from tests.bench_support import benchmark

exp = benchmark("exp_population")


def test_a_budget_read_off_a_longer_curve_is_the_shorter_training():
    genome = sample_genome(cfg.preset("demo").morphology, rng(0, "test"), "g0000")
    envs, horizon = 16, 8  # 128 env steps per update
    configs = {steps: exp.calibration_config(steps, envs, horizon, 64, 0) for steps in (384, 768)}
    short, long_ = (train(make_job(c, 5, to_xml(genome, c.morphology))) for c in configs.values())
    row = exp.at_budget(list(long_.curve), 384)
    assert row is not None and row["env_steps"] == short.env_steps == 384
    assert row["fitness"] == pytest.approx(short.fitness, rel=1e-6)
    assert long_.fitness != pytest.approx(short.fitness, rel=1e-6)  # the window moved on


def test_spreads_between_and_within_creatures():
    rows = [{"creature": c, "steps": 10, "fitness": f, "wall_s": 1.0, "steps_per_s": 10.0}
            for c, fs in (("a", (1.0, 1.2)), ("b", (2.0, 2.4)), ("c", (3.0, 3.0)))
            for f in fs]
    rows.append({"creature": "d", "steps": 10, "fitness": 9.0, "wall_s": 1.0,
                 "steps_per_s": 10.0})  # one seed only: no spread of its own, left out
    (s,) = exp.summarise(rows)
    assert s["creatures"] == 3
    assert s["between_sd"] == pytest.approx(statistics.stdev([1.1, 2.2, 3.0]))
    within = math.sqrt((0.02 + 0.08 + 0.0) / 3)
    assert s["within_sd"] == pytest.approx(within)
    assert s["ratio"] == pytest.approx(s["between_sd"] / within)
    assert "| 10 |" in exp.table([s])
    assert s["rank_vs_largest"] == pytest.approx(1.0)  # the largest budget is itself


def test_rank_correlation():
    assert exp.spearman([1.0, 2.0, 3.0], [10.0, 30.0, 20.0]) == pytest.approx(0.5)
    assert exp.spearman([1.0, 2.0, 3.0], [3.0, 2.0, 1.0]) == pytest.approx(-1.0)


def test_the_calibration_trains_as_the_population_preset():
    preset = cfg.preset("population")
    c = exp.calibration_config(cfg.POPULATION_STEPS, 128, 16, 1024, 0)
    assert (c.task, c.ppo, c.train, c.morphology) \
        == (preset.task, preset.ppo, preset.train, preset.morphology)


def test_verdict_groups_use_the_retrained_fitness_alone():
    # the run's own training chose the agents: its figure is reported, not averaged in
    evolved = exp.group_row("aging", [("c1", 9.0, [2.0, 4.0]), ("c2", 9.0, [6.0, 6.0])])
    assert evolved["creature_means"] == [3.0, 6.0] and evolved["mean"] == 4.5
    assert evolved["se"] == pytest.approx(statistics.stdev([3.0, 6.0]) / math.sqrt(2))
    assert evolved["run_fitness"] == 9.0 and evolved["trainings"] == 4
    initial = exp.group_row("initial", [("g1", 5.0, [1.0]), ("g2", 5.0, [2.0]), ("g3", 1.0, [])])
    assert initial["creature_means"] == [1.0, 2.0]  # g3's retrainings failed: left out
    d = exp.difference(evolved, initial)
    assert d["difference"] == 3.0 and d["se"] == pytest.approx(math.hypot(1.5, 0.5))
    table = exp.verdict_table([evolved, initial], [d])
    assert "| aging | c1, c2 | 9.000 | 4.500 ± 1.500 | 4 |" in table
    assert "| aging - initial | +3.000 ± 1.581 | +1.9 |" in table


def test_run_tables_print_from_an_exported_run(tmp_path):
    import subprocess
    import sys

    from darlei.analysis.export import write_run_table
    from darlei.analysis.rundata import read_run
    from tests.analysis_population import write_run

    table = write_run_table(read_run(write_run(tmp_path / "run")), tmp_path / "run.json.gz")
    root = Path(__file__).parent.parent
    out = subprocess.run([sys.executable, "benchmarks/exp_population.py", "run", str(table)],
                         cwd=root, capture_output=True, text=True, check=True).stdout
    # generation 0: a 10, b 20, c -5; best 20, median 10, 3 ancestors, itself under any parents
    assert "| 0 | 3 | 20.000 | 10.000 | 3 | 3 (3-3) |" in out
    # children d-a 5, e-b -10, g-d 15, h-d -3, j-c 2.5: mean 1.9; residual sums per parent
    # a 3.1, b -11.9, d 8.2, c 0.6: SE sqrt(4/3 x 218.82 / 25) = 3.416
    assert "| all | 5 | 4 | +1.900 ± 3.416 | +2.500 | 40 % | – | – |" in out
    assert "Against the parent's retrained mean" not in out  # no retraining in this run
