"""`darlei evaluate`: choosing agents, seeds, the store table, resuming, refusals, the report.

The trainings here go through the real local executor and the real store, but the job function
is swapped for `fake_train` below (the executor takes any 'module:function'), which returns a
TrainResult made from the job without training; real trainings are in test_evaluate_run.py.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from darlei import config as cfg
from darlei.analysis import evaluation as ev
from darlei.analysis.report import build_report
from darlei.analysis.rundata import read_run
from darlei.cli import main
from darlei.contracts.job import TrainJob
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError, RunError
from darlei.execution.executors import LocalExecutor
from darlei.experiments import evaluate as evaluate_mod
from darlei.experiments.choice import choose
from darlei.experiments.evaluate import parse_steps, parse_tasks, plan, seeds_for
from darlei.seeding import derive_seed
from darlei.store import evaluations
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.evaluations import EvalKey
from darlei.store.records import AgentRecord
from tests.results import finished, train_result

TARGET = f"{__name__}:fake_train"


def fake_train(job: TrainJob, device: str | None, report: Any) -> TrainResult:
    """A 'training' that costs nothing: fitness from the seed, a rising curve, a marker file
    counting how often this (agent, task, seed) was trained."""
    steps = job.config.train.total_steps
    out = Path(job.out_dir or ".")
    out.mkdir(parents=True, exist_ok=True)
    marker = out / "trained"
    marker.write_text(str(int(marker.read_text()) + 1 if marker.exists() else 1))
    (out / "job.json").write_text(json.dumps({"world": job.config.task.world, "steps": steps,
                                              "seed": job.seed, "name": job.name}))
    if job.name == "broken":
        raise ConfigError("this body cannot be trained")
    report(steps, steps, 1000.0)
    level = (job.seed % 1000) / 1000
    points = [{"env_steps": float(s), "fitness": level * s / steps} for s in
              range(steps // 4, steps + 1, steps // 4)]
    return train_result(fitness=level, env_steps=steps, curve=tuple(points))


@functools.cache
def genome(name: str) -> str:
    """A valid genome called `name` (a job carries its MJCF, built before it is sent)."""
    from darlei.morphology.sample import sample_genome
    from darlei.seeding import rng

    return sample_genome(cfg.preset("smoke").morphology, rng(0, "test", name), name).to_json()


def agent(i: int, fitness: float | None, status: str = "done", generation: int = 0,
          name: str | None = None) -> AgentRecord:
    return AgentRecord(id=name or f"a{i}", created=i, generation=generation, parent_id=None,
                       mutation=None, genome_json=genome(name or f"a{i}"),
                       status=status, result=finished(fitness))


def make_run(path: Path, records: list[AgentRecord], seed: int = 7) -> Path:
    """A real store holding `records` as they are (done ones with their fitness)."""
    config = cfg.override(cfg.preset("smoke"), [f"seed={seed}"])
    with Store.create(path, config) as store:
        store.add([dataclasses.replace(r, status="pending", result=None) for r in records])
        for r in records:
            if r.status in ("done", "running"):
                store.mark_running(r.id, "cpu:0")
            if r.status == "done":
                store.mark_done(r.id, train_result(fitness=r.fitness))
            if r.status == "failed":
                store.mark_failed(r.id, "unstable")
    return path


def fake_executor(workers: int) -> LocalExecutor:
    return LocalExecutor(workers, target=TARGET)


# -- choosing agents, tasks, steps and seeds -----------------------------------------------------

def test_choose_best_last_generation_and_ids() -> None:
    records = [agent(0, 1.0), agent(1, 3.0), agent(2, None, "failed", 1), agent(3, 2.0, "done", 1),
               agent(4, 0.5, "done", 1), agent(5, None, "running", 2)]
    assert [r.id for r in choose(records, "best:2")] == ["a1", "a3"]
    assert [r.id for r in choose(records, "best:50")] == ["a1", "a3", "a0", "a4"]
    # the latest generation with a finished agent (gen 2 has none), fittest first
    assert [r.id for r in choose(records, "last-generation")] == ["a3", "a4"]
    assert [r.id for r in choose(records, "a4, a0,a4")] == ["a4", "a0"]  # order kept, no repeats


@pytest.mark.parametrize(("spec", "message"), [
    ("best:0", "best:K with K >= 1"), ("best:x", "best:K with K >= 1"),
    ("nobody", "no agent 'nobody' in the run"),
    ("a0,a2", "agent 'a2' has not finished training (it is failed)"),
    ("a5", "agent 'a5' has not finished training (it is running)"),
    (" , ", "needs best:K, last-generation or agent ids")])
def test_choose_refuses_by_name(spec: str, message: str) -> None:
    records = [agent(0, 1.0), agent(2, None, "failed"), agent(5, None, "running")]
    with pytest.raises(ConfigError, match=re.escape(message)):
        choose(records, spec)


def test_choose_without_a_finished_agent() -> None:
    with pytest.raises(RunError, match="no agent of the run has finished training"):
        choose([agent(0, None, "pending"), agent(1, None, "failed")], "best:1")


def test_tasks_and_steps_are_checked() -> None:
    assert parse_tasks("flat, variable,flat") == ("flat", "variable")
    with pytest.raises(ConfigError, match=r"unknown task 'hilly' \(known: flat, variable"):
        parse_tasks("flat,hilly")
    with pytest.raises(ConfigError, match="at least one task"):
        parse_tasks(" , ")
    assert parse_steps("1e3") == parse_steps("1_000") == parse_steps(1000) == 1000
    for bad in ("0", "-5", "1.5", "lots", "nan"):
        with pytest.raises(ConfigError, match="--steps"):
            parse_steps(bad)


def test_seeds_are_keyed_by_agent_task_and_index() -> None:
    assert seeds_for(7, "a1", "flat", 3) == [derive_seed(7, "evaluate", "a1", "flat", k)
                                             for k in range(3)]
    assert seeds_for(7, "a1", "flat", 2) == seeds_for(7, "a1", "flat", 3)[:2]
    everything = [s for a in ("a1", "a2") for t in ("flat", "variable")
                  for s in seeds_for(7, a, t, 3)]
    assert len(set(everything)) == len(everything)  # distinct across agents, tasks, indices
    assert set(seeds_for(8, "a1", "flat", 3)).isdisjoint(seeds_for(7, "a1", "flat", 3))
    keys = plan(7, ["a1", "a2"], ["flat", "variable"], 500, 2)
    assert len(keys) == 8 and len({k.key for k in keys}) == 8
    assert all(k.seed == seeds_for(7, k.agent_id, k.task, 2)[k.seed_index] for k in keys)


def test_task_config_sets_world_and_budget_only() -> None:
    base = cfg.preset("smoke")
    c = evaluate_mod.task_config(base, "variable", 4096, threads=1)
    assert (c.task.world, c.train.total_steps, c.train.torch_threads) == ("variable", 4096, 1)
    knobs = {path for path, _ in cfg.leaves(c) if path.startswith("task.variable.")}
    assert knobs  # the new world's own config, with its defaults
    assert cfg.first_difference(base, c, {"task.world", "train.total_steps",
                                          "train.torch_threads", "task.nthread", *knobs}) is None
    # a run evolved with collisions (the paper preset) is evaluated with each body alone
    paper = evaluate_mod.task_config(cfg.preset("paper"), "variable", 4096)
    assert (paper.task.world, paper.task.collisions) == ("variable", False)


# -- the store table -------------------------------------------------------------------------------

def test_store_round_trip_keeps_state_and_thins_curves(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0), agent(1, 2.0)])
    keys = plan(7, ["a0", "a1"], ["flat"], 1000, 2)
    curve = tuple({"env_steps": float(100 * i), "fitness": 0.01 * i} for i in range(1, 501))
    with Store.open(run) as store:
        assert evaluations.read(store) == []  # no table yet
        evaluations.add_pending(store, keys)
        evaluations.record(store, keys[0], train_result(fitness=2.5, env_steps=1024,
                                                        mean_reward=2.4, curve=curve))
        evaluations.record(store, keys[1], None, "worker died\n  (at x.py)")
        evaluations.add_pending(store, keys)  # queued again: results are kept
    with Store.open(run, readonly=True) as store:
        rows = {r.key: r for r in evaluations.read(store)}
    done, failed = rows[keys[0].key], rows[keys[1].key]
    assert (done.status, done.fitness, done.mean_reward, done.env_steps, done.seed) == (
        "done", 2.5, 2.4, 1024, keys[0].seed)
    assert done.auc == pytest.approx(np.mean([0.01 * i for i in range(1, 501)]))
    x, y = done.curve_points()
    assert len(x) == evaluations.CURVE_POINTS and (x[0], x[-1]) == (100.0, 50000.0)
    assert np.allclose(y, x / 10000)
    assert (failed.status, failed.failure) == ("failed", "worker died (at x.py)")
    assert {rows[k.key].status for k in keys[2:]} == {"pending"}
    assert evaluations.thin(3) == [0, 1, 2] and evaluations.thin(1000, 5) == [0, 250, 500, 749, 999]


def test_evaluate_trains_what_is_missing_and_resumes(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0), agent(1, 3.0), agent(2, 2.0)])
    lines: list[str] = []
    progress: list[evaluate_mod.Progress] = []
    keys = evaluate_mod.evaluate(run, ["flat", "variable"], "best:2", 400, 2, workers=2,
                                 make_executor=fake_executor, on_event=lines.append,
                                 on_progress=progress.append)
    assert lines[0] == "2 agents x 2 tasks x 2 seeds, 400 env steps each: 0 done, 8 to train"
    assert len(lines) == 9 and lines[-1].endswith("(8/8)")
    last = progress[-1]
    assert (last.done, last.total, last.running, last.steps_done, last.steps_total) == (
        8, 8, 0, 3200, 3200)
    assert last.eta_s == 0.0 and all(p.steps_done <= p.steps_total for p in progress)
    assert len(keys) == 8 and {k.agent_id for k in keys} == {"a1", "a2"}
    with Store.open(run, readonly=True) as store:
        rows = evaluations.read(store)
    assert len(rows) == 8 and {r.status for r in rows} == {"done"}
    for k in keys:
        out = evaluate_mod.out_dir(run, k)
        assert out == run / "agents" / k.agent_id / "evaluate" / f"{k.task}-400" / \
            f"seed-{k.seed_index}"
        assert json.loads((out / "job.json").read_text()) == {
            "world": k.task, "steps": 400, "seed": k.seed, "name": k.agent_id}
    # one result lost (as if killed before it was stored), one more seed asked: only those train
    with Store.open(run) as store:
        store._conn.execute("UPDATE evaluations SET status = 'pending' WHERE agent_id = 'a1' "
                            "AND task = 'variable' AND seed_index = 0")
        store._conn.commit()
    lines.clear()
    evaluate_mod.evaluate(run, ["flat", "variable"], "best:2", 400, 3, make_executor=fake_executor,
                          on_event=lines.append)
    assert lines[0].endswith("7 done, 5 to train")
    trained = {k.key: int((evaluate_mod.out_dir(run, k) / "trained").read_text())
               for k in plan(7, ["a1", "a2"], ["flat", "variable"], 400, 3)}
    assert trained[("a1", "variable", 400, 0)] == 2
    assert sorted(trained.values()) == [1] * 11 + [2]
    # another budget is another measurement, kept beside the first
    evaluate_mod.evaluate(run, ["flat"], "a0", 800, 1, make_executor=fake_executor)
    with Store.open(run, readonly=True) as store:
        assert sorted({(r.steps, r.agent_id) for r in evaluations.read(store)}) == [
            (400, "a1"), (400, "a2"), (800, "a0")]


def test_a_failed_training_is_stored_and_retried(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0, name="broken"), agent(1, 2.0)])
    evaluate_mod.evaluate(run, ["flat"], "broken,a1", 400, 1, make_executor=fake_executor)
    with Store.open(run, readonly=True) as store:
        rows = {r.agent_id: r for r in evaluations.read(store)}
    assert rows["broken"].status == "failed" and "cannot be trained" in rows["broken"].failure
    assert rows["a1"].status == "done"
    with pytest.raises(RunError, match="no evaluation training finished .*cannot be trained"):
        evaluate_mod.evaluate(run, ["flat"], "broken", 400, 1, make_executor=fake_executor)
    key = plan(7, ["broken"], ["flat"], 400, 1)[0]
    assert (evaluate_mod.out_dir(run, key) / "trained").read_text() == "2"  # retried


def test_a_second_engine_is_refused(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0)])
    with EngineLock(RunLayout(run)), pytest.raises(RunError, match="another engine is running"):
        evaluate_mod.evaluate(run, ["flat"], "best:1", 400, 1, make_executor=fake_executor)


# -- the command line ------------------------------------------------------------------------------

@pytest.mark.parametrize(("args", "message"), [
    (["--tasks", "flat", "--steps", "0"], "--steps must be a whole number of env steps >= 1"),
    (["--tasks", "flat", "--steps", "-3"], "--steps must be a whole number of env steps >= 1"),
    (["--tasks", "flat,mars", "--steps", "100"], "unknown task 'mars' (known: flat, variable"),
    (["--tasks", "flat", "--steps", "100", "--agents", "zz9"], "no agent 'zz9' in the run"),
    (["--tasks", "flat", "--steps", "100", "--seeds", "0"], "--seeds must be >= 1"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args: list[str],
                                          message: str) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0)])
    assert main(["evaluate", str(run), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("darlei: error: ") and message in err and err.count("\n") == 1, err
    with Store.open(run, readonly=True) as store:
        assert evaluations.read(store) == []  # nothing written


def test_no_store_and_no_finished_agent_are_one_line(tmp_path, capsys) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["evaluate", str(tmp_path / "empty"), "--tasks", "flat", "--steps", "100"]) == 2
    err = capsys.readouterr().err
    assert err == f"darlei: error: no run in {tmp_path / 'empty'} (missing population.sqlite)\n"
    run = make_run(tmp_path / "run", [agent(0, None, "pending"), agent(1, None, "failed")])
    assert main(["evaluate", str(run), "--tasks", "flat", "--steps", "100"]) == 2
    err = capsys.readouterr().err
    assert "no agent of the run has finished training" in err and err.count("\n") == 1


# -- the report ------------------------------------------------------------------------------------

def filled_run(path: Path) -> Path:
    """A run whose store holds evaluation rows written by hand (no training)."""
    run = make_run(path, [agent(0, 1.0), agent(1, 3.0), agent(2, 2.0)])
    keys = (plan(7, ["a1", "a0"], ["variable", "flat"], 1000, 2)
            + plan(7, ["a2"], ["flat"], 1000, 1))
    with Store.open(run) as store:
        evaluations.add_pending(store, keys)
        for k in keys:
            if k.agent_id == "a0" and k.task == "variable" and k.seed_index == 1:
                evaluations.record(store, k, None, "unstable simulation")
                continue
            top = {"a1": 2.0, "a0": 1.0, "a2": 1.5}[k.agent_id] + 0.1 * k.seed_index
            top += 1.0 if k.task == "flat" else 0.0
            curve = tuple({"env_steps": 250.0 * i, "fitness": top * i / 4} for i in range(1, 5))
            evaluations.record(store, k, train_result(fitness=top, curve=curve))
    return run


def test_transfer_table_and_curves_from_rows(tmp_path) -> None:
    run = filled_run(tmp_path / "run")
    data = read_run(run)
    rows = ev.load(run)
    table = ev.transfer(data.records, rows)
    assert table.agents == ("a1", "a2", "a0")  # fittest in the run first
    assert table.columns == (("variable", 1000), ("flat", 1000))  # tasks as first queued
    a1 = table.cell("a1", ("flat", 1000))
    assert a1.fitness == (3.0, 3.1) and a1.fitness_mean == pytest.approx(3.05)
    assert a1.fitness_sd == pytest.approx(math.sqrt(0.005))
    assert a1.auc_mean == pytest.approx(np.mean([3.05 * i / 4 for i in range(1, 5)]))
    a0 = table.cell("a0", ("variable", 1000))
    assert (a0.fitness, a0.failed, math.isnan(a0.fitness_sd)) == ((1.0,), 1, True)
    assert table.cell("a2", ("variable", 1000)) is None
    assert table.leader(("flat", 1000), "fitness") == "a1"
    assert table.leader(("flat", 1000), "auc") == "a1"
    lines = ev.curves(table, rows)
    (c1, c2, c0) = lines[("flat", 1000)]
    assert (c1.agent_id, c1.seeds, c2.seeds) == ("a1", 2, 1)
    assert np.allclose(c1.env_steps, [250, 500, 750, 1000])
    assert np.allclose(c1.mean, [3.05 * i / 4 for i in range(1, 5)])
    assert np.allclose(c1.low, [3.0 * i / 4 for i in range(1, 5)])
    assert [c.agent_id for c in lines[("variable", 1000)]] == ["a1", "a0"]


def test_report_shows_the_transfer_table_and_curves(tmp_path) -> None:
    run = filled_run(tmp_path / "run")
    out = tmp_path / "report"
    html = build_report(read_run(run), out_dir=out, thumbnails=False).read_text()
    assert "<h2>Evaluation tasks</h2>" in html
    section = html.split("<h2>Evaluation tasks</h2>")[1].split("<h2>")[0]
    assert "flat (1,000 env steps)" in section and "variable (1,000 env steps)" in section
    assert "<b>3.050 ± 0.071</b>" in section  # a1 on flat: the best of its column
    assert "(1 failed)" in section and "learning speed (AUC)" in section
    assert section.index('href="#agent-a1"') < section.index('href="#agent-a0"')
    assert 'src="figures/evaluation.png"' in section
    assert (out / "figures" / "evaluation.png").stat().st_size > 1000
    assert (out / "figures" / "evaluation.svg").is_file()


def test_report_without_evaluations_says_how_to_get_them(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0)])
    out = tmp_path / "report"
    html = build_report(read_run(run), out_dir=out, thumbnails=False).read_text()
    section = html.split("<h2>Evaluation tasks</h2>")[1].split("<h2>")[0]
    assert "Not measured" in section and "darlei evaluate" in section
    assert not (out / "figures" / "evaluation.png").exists()


def test_evaluate_prints_the_table_as_json(tmp_path, capsys, monkeypatch) -> None:
    run = make_run(tmp_path / "run", [agent(0, 1.0), agent(1, 3.0)])
    real = evaluate_mod.evaluate
    monkeypatch.setattr(evaluate_mod, "evaluate", lambda *a, **k: real(
        *a, **{**k, "make_executor": fake_executor}))
    assert main(["evaluate", str(run), "--tasks", "flat", "--steps", "400", "--agents",
                 "best:2", "--seeds", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [a["id"] for a in out["agents"]] == ["a1", "a0"]
    assert out["tasks"] == [{"task": "flat", "steps": 400}]
    cell = out["cells"][0]
    assert cell["agent"] == "a1" and len(cell["fitness"]) == 2 and cell["failed"] == 0
    assert cell["fitness_mean"] == pytest.approx(np.mean(cell["fitness"]))
    assert main(["evaluate", str(run), "--tasks", "flat", "--steps", "400", "--agents",
                 "best:2", "--seeds", "2"]) == 0
    captured = capsys.readouterr()
    assert "2 agents x 1 task x 2 seeds, 400 env steps each: 4 done, 0 to train" in captured.err
    assert "flat, 400 env steps per training" in captured.out and "a1  run 3.000" in captured.out
    # without --tasks: DERL's eight evaluation tasks
    assert main(["evaluate", str(run), "--steps", "400", "--agents", "a0", "--seeds", "1",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [t["task"] for t in out["tasks"]] == [
        "patrol", "point_nav", "obstacle", "incline", "push_box_incline", "exploration",
        "escape_bowl", "manipulate_ball"]


def test_evaluation_key_matches_its_row() -> None:
    k = EvalKey("a1", "flat", 100, 2, 99)
    row = evaluations.Evaluation("a1", "flat", 100, 2, 99, "pending")
    assert k.key == row.key == ("a1", "flat", 100, 2)
