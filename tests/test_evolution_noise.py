"""`darlei noise`: choosing agents, spreads and the tournament flip rate; a real retraining."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from darlei.analysis.noise import Spread, flip_rate, fresh_lottery, lottery_rate, spreads
from darlei.cli import main
from darlei.cli.common import batch_display
from darlei.errors import ConfigError
from darlei.execution.batch import Progress
from darlei.experiments.noise import choose, seeds_for
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain
from tests.results import finished


def rec(i: int, fitness: float | None, status: str = "done", generation: int = 0) -> AgentRecord:
    return AgentRecord(id=f"a{i}", created=i, generation=generation, parent_id=None,
                       mutation=None, genome_json="{}", status=status,
                       result=finished(fitness))


def test_choose_best_and_by_id() -> None:
    records = [rec(0, 1.0), rec(1, 3.0), rec(2, None, "failed"), rec(3, 2.0)]
    assert [r.id for r in choose(records, "best:2")] == ["a1", "a3"]
    assert [r.id for r in choose(records, "a0, a3")] == ["a0", "a3"]
    for bad in ("best:0", "best:x", "a2", "nobody", ""):
        with pytest.raises(ConfigError):
            choose(records, bad)


def test_choose_among_the_initial_population() -> None:
    records = [rec(0, 1.0), rec(1, 3.0), rec(2, 9.0, generation=1), rec(3, 2.0),
               rec(4, 5.0, generation=2)]
    assert [r.id for r in choose(records, "best:2")] == ["a2", "a4"]
    assert [r.id for r in choose(records, "best:2", initial=True)] == ["a1", "a3"]
    assert [r.id for r in choose(records, "best:9", initial=True)] == ["a1", "a3", "a0"]
    with pytest.raises(ConfigError, match="initial population"):
        choose(records, "a2", initial=True)


def test_seeds_are_per_agent_and_stable() -> None:
    assert seeds_for(0, "a1", 2) == seeds_for(0, "a1", 3)[:2]
    assert set(seeds_for(0, "a1", 2)).isdisjoint(seeds_for(0, "a2", 2))


def test_lottery_baseline_is_that_of_a_simulated_lottery() -> None:
    # participants drawn with replacement: not 1 - 1/4 = 0.75
    assert [round(fresh_lottery(n, 4), 2) for n in (3, 4, 10)] == [0.56, 0.61, 0.70]
    assert fresh_lottery(2, 2) == 0.25 and math.isnan(fresh_lottery(1))
    assert fresh_lottery(10_000, 4) == pytest.approx(0.75, abs=1e-3)
    gen = np.random.default_rng(11)  # agents whose every training is pure luck
    for n, m in ((4, 3), (3, 2), (10, 5)):
        rates = [flip_rate([Spread(str(i), gen.normal(), tuple(gen.normal(size=m - 1)))
                            for i in range(n)], 4, trials=4000, seed=s) for s in range(60)]
        shape = [Spread(str(i), 0.0, (0.0,) * (m - 1)) for i in range(n)]
        assert lottery_rate(shape) == pytest.approx(np.mean(rates), abs=0.02)
        assert lottery_rate(shape) < fresh_lottery(n)  # a redraw may be the run's training
    many = [Spread(str(i), 0.0, (0.0,) * 199) for i in range(4)]
    assert lottery_rate(many) == pytest.approx(fresh_lottery(4), abs=0.015)
    assert lottery_rate(many) == lottery_rate(many) and math.isnan(lottery_rate(many[:1]))


def test_flip_rate_zero_without_noise_and_high_for_a_lottery() -> None:
    clear = [Spread("a", 3.0, (3.0, 3.0)), Spread("b", 2.0, (2.0, 2.0)),
             Spread("c", 1.0, (1.0, 1.0))]
    assert flip_rate(clear) == 0.0
    # the same three outcomes for every agent: the run's winner is pure luck
    lottery = [Spread("a", 3.0, (1.0, 2.0)), Spread("b", 2.0, (1.0, 3.0)),
               Spread("c", 1.0, (2.0, 3.0))]
    assert 0.3 < flip_rate(lottery) < 0.8
    # overlapping spreads flip less often than a lottery, more than none
    overlap = [Spread("a", 3.0, (2.8, 3.1)), Spread("b", 2.9, (2.5, 2.6)),
               Spread("c", 1.0, (1.1, 0.9))]
    assert 0.0 < flip_rate(overlap) < flip_rate(lottery)
    assert flip_rate(overlap) == flip_rate(overlap)  # seeded


def test_spreads_from_rows() -> None:
    records = [rec(0, 1.0), rec(1, 3.0)]
    rows = [Retrain("a1", 5, "done", fitness=2.0), Retrain("a1", 6, "done", fitness=4.0),
            Retrain("a0", 5, "failed", failure="x"), Retrain("a0", 6, "pending")]
    (s,) = spreads(records, rows)
    assert (s.agent_id, s.all, s.mean) == ("a1", (3.0, 2.0, 4.0), 3.0)
    assert s.sd == pytest.approx(1.0)


def test_noise_and_evaluate_show_progress_with_an_eta_without_a_terminal(capsys) -> None:
    with batch_display(False, "noise") as (say, on_progress):
        say("a1 seed 5: fitness 1.0")
        on_progress(Progress(0, 2, 1, 0, 1000, 1.0, None))  # speed not measured yet: no line
        on_progress(Progress(0, 2, 1, 100, 1000, 2.0, 50.0))  # measured: a line at once
        on_progress(Progress(1, 2, 1, 500, 1000, 30.0, 16.7))  # within the minute: none
        on_progress(Progress(1, 2, 1, 900, 1000, 65.0, 13.8))  # a minute later
    err = capsys.readouterr().err
    lines = [line.strip() for line in err.splitlines() if "progress:" in line]
    assert lines == ["progress: 100 of 1,000 env steps, trainings 0/2  running 1  50 steps/s, "
                     "ETA 18 s", "progress: 900 of 1,000 env steps, trainings 1/2  running 1  "
                     "14 steps/s, ETA 7 s"]
    assert "a1 seed 5: fitness 1.0" in err
    assert max(len(line) for line in err.splitlines()) > 80  # whole lines, not cut at 80
    with batch_display(True, "noise") as (say, on_progress):  # --json: nothing
        say("x")
        on_progress(Progress(0, 1, 1, 10, 100, 2.0, 5.0))
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_noise_retrains_stores_and_resumes(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    assert main(["evolve", "--preset", "smoke", "--run-dir", str(run), "--json",
                 "--set", "evolution.generations=0", "--set", "train.total_steps=2048"]) == 0
    capsys.readouterr()
    assert main(["noise", str(run), "--agents", "best:2", "--seeds", "1", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert len(first["agents"]) == 2 and all(len(a["retrains"]) == 1 for a in first["agents"])
    assert all((run / "agents" / a["id"] / "noise").is_dir() for a in first["agents"])
    assert main(["noise", str(run), "--agents", "best:2", "--seeds", "1", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == first  # nothing trained again
    # --initial: a run without children has the same best initial agents, nothing to train
    assert main(["noise", str(run), "--agents", "best:2", "--initial", "--seeds", "1",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == first
    assert main(["noise", str(run), "--agents", "best:1", "--seeds", "2"]) == 0
    err = capsys.readouterr().err  # one more training: its progress line with the ETA
    assert "progress:" in err and "ETA" in err and "0 done, 1 to train" not in err
    assert main(["noise", str(run), "--agents", "best:0"]) == 2
    capsys.readouterr()
