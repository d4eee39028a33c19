"""The queue of repeated runs (benchmarks/exp_repeats.py): its order, what each retraining item
retrains where, its states on a real store, and (slow) a whole queue on the smoke preset."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from darlei.experiments.noise import seeds_for
from darlei.store import retrains
from darlei.store.db import Store
from tests.analysis_population import population, write_run
from tests.results import train_result

ROOT = Path(__file__).resolve().parent.parent
_SPEC = importlib.util.spec_from_file_location("exp_repeats", ROOT / "benchmarks" / "exp_repeats.py")
exp = importlib.util.module_from_spec(_SPEC)
sys.modules["exp_repeats"] = exp  # its dataclasses look their module up
_SPEC.loader.exec_module(exp)


def test_the_queue_pairs_each_seed_then_judges_it():
    names = [i.name for i in exp.queue()]
    # the population-brain arm of seed 1 right after its aging run, then its experiment
    # and the fresh-exploration brain arm of seed 1 right after it
    assert names[:9] == ["evolve aging seed 1", "evolve brain seed 1", "brain experiment seed 1",
                         "evolve brainfresh seed 1", "brainfresh experiment seed 1",
                         "parents aging seed 1", "evolve random seed 1", "verdict seed 1",
                         "evolve aging seed 2"]
    # the other brain seeds and seed 0's parents after the last verdict: they do not hold up
    # the paired verdicts; fitness sharing last
    sharing = [f"{what} seed {s}" for s in exp.SHARING_SEEDS
               for what in ("evolve sharing", "sharing verdict")]
    assert names[-8 - len(sharing):] == [
        "evolve aging seed 0", "evolve random seed 0", "verdict seed 0",
        "evolve brainfresh seed 2", "brainfresh experiment seed 2", "evolve brainfresh seed 3",
        "brainfresh experiment seed 3", "parents aging seed 0", *sharing]
    assert exp.SHARING_SEEDS == (1, 2, 3)
    assert sum("brain" in n for n in names) == 2 * len(exp.BRAIN_SEEDS + exp.FRESH_SEEDS)
    assert sum(n.startswith("verdict") for n in names) == 5 == len(exp.SEEDS)


def _random_search_of(aging):
    """A random-search run of the same seed: the same generation 0, parentless children."""
    return [r if r.generation == 0 else dataclasses.replace(r, parent_id=None, mutation=None)
            for r in aging]


def test_an_initial_body_is_retrained_once_in_the_aging_store():
    aging = population()
    random = _random_search_of(aging)
    groups = exp.verdict_groups(aging, random, best=3)
    assert [r.id for r in groups["aging"]["best"]] == ["g", "b", "d"]
    assert [r.id for r in groups["aging"]["lineages"]] == ["g", "b", "j"]
    assert [r.id for r in groups["initial"]["best"]] == ["b", "a", "c"]
    assert [r.id for r in groups["random"]["best"]] == ["g", "b", "d"]
    plan = exp.verdict_retraining(groups, aging, seed=4)
    # random search's b is the aging run's b (same genome, same training): retrained there
    assert plan.per_run == {"aging-s4": ["g", "b", "d", "j", "a", "c"], "random-s4": ["g", "d"]}
    by_id = {r.id: r for r in aging}
    assert exp.home_of("random", random[1], by_id, 4) == ("aging-s4", "b")
    assert exp.home_of("random", random[6], by_id, 4) == ("random-s4", "random-s4/g")
    assert exp.home_of("aging", aging[6], by_id, 4) == ("aging-s4", "aging-s4/g")
    other = dataclasses.replace(random[1], result=train_result(fitness=1.0))
    assert exp.home_of("random", other, by_id, 4) == ("random-s4", "random-s4/b")


def test_a_parents_item_goes_from_waiting_to_finished(tmp_path):
    settings = exp.Settings(runs=tmp_path / "runs", data=tmp_path / "data", preset="smoke",
                            seeds=(4,), parents=(4,))
    item = next(i for i in exp.queue(settings) if i.kind == "parents")
    assert exp.state(item, settings) == "waiting for evolve aging seed 4"
    run = write_run(settings.runs / "aging-s4")  # 9 of the smoke preset's 8 agents ended
    assert exp.state(item, settings) == "new (0 of 8 retrainings)"  # d, a, b, c x 2 seeds
    with Store.open(run) as store:
        seed = store.config().seed
        pairs = [(a, s) for a in ("d", "a", "b", "c") for s in seeds_for(seed, a, 2)]
        retrains.add_pending(store, pairs)
        for a, s in pairs[:3]:
            retrains.record(store, a, s, train_result(fitness=1.0))
    assert exp.state(item, settings) == "partial (3 of 8 retrainings)"
    with Store.open(run) as store:
        for a, s in pairs[3:]:
            retrains.record(store, a, s, None, "simulation unstable")
    assert exp.state(item, settings) == "to export (8 retrainings ended)"
    exp.export(run, settings.data)
    assert exp.state(item, settings) == "finished"
    with Store.open(run) as store:  # a retraining more: the table is out of date again
        retrains.add_pending(store, [("g", 1)])
    assert exp.state(item, settings) == "to export (8 retrainings ended)"


@pytest.mark.slow
def test_a_whole_queue_on_the_smoke_preset(tmp_path):
    """Both arms of one seed, the parents and the verdict: real evolutions and retrainings."""
    args = ["--runs", str(tmp_path / "runs"), "--data", str(tmp_path / "data"), "--preset",
            "smoke", "--seeds", "3", "--parents", "3", "--brains", "", "--fresh", "",
            "--sharing", "3", "--set", "train.total_steps=2048"]
    script = str(ROOT / "benchmarks" / "exp_repeats.py")
    subprocess.run([sys.executable, script, "loop", *args], cwd=tmp_path, check=True)
    plan = subprocess.run([sys.executable, script, "plan", *args], cwd=tmp_path, check=True,
                          capture_output=True, text=True).stdout
    assert plan.count("finished") == 6, plan
    again = subprocess.run([sys.executable, script, "next", *args], cwd=tmp_path)
    assert again.returncode == 3  # nothing left: nothing is trained again

    from darlei.analysis import verdict as vd
    from darlei.analysis.export import read_run_table

    v = vd.load(tmp_path / "data" / "verdict.json")
    (sv,) = v.seeds.values()
    aging = read_run_table(tmp_path / "data" / "runs" / "aging-s3.json.gz")
    random = read_run_table(tmp_path / "data" / "runs" / "random-s3.json.gz")
    sharing = read_run_table(tmp_path / "data" / "runs" / "sharing-s3.json.gz")
    assert len(aging.records) == len(random.records) == len(sharing.records) == 8
    assert sharing.config.evolution.selection == "fitness_sharing"
    assert set(sv.arms) == {"aging", "random", "initial", "sharing"}
    for arm, a in sv.arms.items():
        for group in a.groups.values():
            for body in group.bodies:
                assert len(body.retrained) == 3, (arm, body)
                source = {"aging-s3": aging, "random-s3": random,
                          "sharing-s3": sharing}[body.retrained_in]
                rows = {(r.agent_id, r.seed): r.fitness for r in source.retrains}
                assert [rows[(body.id, s)] for s in body.seeds] == list(body.retrained)
    # every parent of a done child has its 2 seeds in the exported table
    from darlei.analysis import frames

    done = {(r.agent_id, r.seed) for r in aging.retrains if r.status == "done"}
    for parent in frames.parents(aging.records):
        assert all((parent, s) in done for s in seeds_for(aging.config.seed, parent, 2))
    # the report of the real aging run: its windows hold each child's parent, and it shows the
    # mutation effects against the retrained parents with their neutral bands
    from darlei.analysis import nulls
    from darlei.analysis.report import build_report
    from darlei.analysis.rundata import read_run

    run = read_run(tmp_path / "runs" / "aging-s3")
    wins = nulls.windows(run.records, run.config.evolution.tournaments_per_generation)
    assert wins and all(r.parent_id in wins[r.id] for r in run.records if r.parent_id)
    page = build_report(run, out_dir=tmp_path / "report", thumbnails=False,
                        compare=[read_run(tmp_path / "runs" / "random-s3")]).read_text()
    assert "<h3>Against the retrained parent</h3>" in page
    assert "<th>neutral: mean (95 %)</th>" in page and "with random parents (95 %)" in page
    assert "is drawn as the reference" in page
    printed = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "exp_population.py"),
                              "tables", str(tmp_path / "data" / "verdict.json")], check=True,
                             capture_output=True, text=True).stdout
    assert "| 3 |" in printed and json.loads((tmp_path / "data" / "verdict.json").read_text())
    assert "aging - fitness sharing, 5 best" in printed


def test_the_brain_experiment_waits_for_both_runs_and_ends_with_its_data(tmp_path):
    settings = exp.Settings(runs=tmp_path / "runs", data=tmp_path / "data" / "population",
                            preset="smoke", seeds=(4,), parents=(), brains=(4,))
    item = next(i for i in exp.queue(settings) if i.kind == "brain")
    assert exp.state(item, settings) == ("waiting for evolve aging seed 4, evolve brain seed 4")
    write_run(settings.runs / "aging-s4")
    write_run(settings.runs / "brain-s4")
    assert exp.state(item, settings) == "new or partial"
    data = exp.brain_data(settings, 4)
    assert data == tmp_path / "data" / "brain" / "exp_brain-s4.json"
    data.parent.mkdir(parents=True)
    data.write_text("{}")
    assert exp.state(item, settings) == "finished"


def test_the_fresh_brain_arm_has_its_own_runs_and_data(tmp_path):
    settings = exp.Settings(runs=tmp_path / "runs", data=tmp_path / "data" / "population",
                            preset="smoke", seeds=(4,), parents=(), brains=(), fresh=(4,))
    names = [i.name for i in exp.queue(settings)]
    assert names == ["evolve aging seed 4", "evolve brainfresh seed 4",
                     "brainfresh experiment seed 4", "evolve random seed 4", "verdict seed 4"]
    assert "evolution.brain_exploration=fresh" in exp.BRAIN_ARMS["brainfresh"]
    assert "evolution.brain_exploration=merged" in exp.BRAIN_ARMS["brain"]  # not the default
    item = exp.queue(settings)[2]
    write_run(settings.runs / "aging-s4")
    assert exp.state(item, settings) == "waiting for evolve brainfresh seed 4"
    write_run(settings.runs / "brainfresh-s4")
    assert exp.state(item, settings) == "new or partial"
    assert exp.brain_data(settings, 4, "brainfresh") == (
        tmp_path / "data" / "brain" / "exp_brainfresh-s4.json")
    assert exp.brain_results(settings, 4, "brainfresh") == (
        tmp_path / "runs" / "exp_brainfresh-s4.json")


def test_the_sharing_verdict_adds_its_arm_to_the_seed(tmp_path):
    """The extra arm's groups are retrained in its own store (an initial body that is the aging
    run's, in the aging store) and join the seed's entry without touching the pair's arms."""
    from darlei.analysis import verdict as vd

    settings = exp.Settings(runs=tmp_path / "runs", data=tmp_path / "data", preset="smoke",
                            seeds=(4,), parents=(), brains=(), fresh=(), sharing=(4,))
    items = exp.queue(settings)
    assert [i.name for i in items][-2:] == ["evolve sharing seed 4", "sharing verdict seed 4"]
    judge = items[-1]
    assert exp.state(judge, settings) == "waiting for evolve aging seed 4, evolve sharing seed 4"
    write_run(settings.runs / "aging-s4")
    write_run(settings.runs / "random-s4", fresh=True)
    write_run(settings.runs / "sharing-s4", fresh=True)
    plan = exp.retraining_of(judge, settings.runs)
    # its children in its own store; its initial bodies are the aging run's (same genome, same
    # training): retrained there
    assert plan.per_run == {"sharing-s4": ["g", "d", "h"], "aging-s4": ["b", "a"]}
    for item in (items[-3], judge):  # the pair's verdict first, then sharing's
        for name, ids in exp.retraining_of(item, settings.runs).per_run.items():
            with Store.open(settings.runs / name) as store:
                seed = store.config().seed
                pairs = [(a, s) for a in ids for s in seeds_for(seed, a, exp.VERDICT_SEEDS)]
                retrains.add_pending(store, pairs)
                for a, s in pairs:
                    retrains.record(store, a, s, train_result(fitness=1.0 + s % 7 / 10))
        assert exp.state(item, settings).startswith("to export")
        exp.do(item, settings)
        assert exp.state(item, settings) == "finished"
    v = vd.load(tmp_path / "data" / "verdict.json")
    assert set(v.seeds[4].arms) == {"aging", "random", "initial", "sharing"}
    assert v.seeds[4].arms["aging"] == exp.seed_verdict(4, settings.runs).arms["aging"]
    assert exp.state(items[-3], settings) == "finished"  # the pair's verdict still holds
    assert [x.body for x in v.seeds[4].arms["sharing"].groups["best"].bodies][:2] == [
        "sharing-s4/g", "b"]
