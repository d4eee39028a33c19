"""The evolution engine end to end, with real morphology, MuJoCo and PPO (tiny budgets).

Every run here trains real creatures; the budgets are cut to a few thousand env steps so an
agent takes about a second. The checks are the run's invariants (count, lineage, generations,
completion order, artifacts), not fitness values.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from darlei import config as cfg
from darlei.cli import main
from darlei.errors import ConfigError, RunError
from darlei.evolution import selection
from darlei.evolution.engine import _insert_initial, evolve, local_executor
from darlei.evolution.status import summarize
from darlei.morphology.genome import Genome
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from tests.kill_support import kill_after, resume_command, tiny_evolve
from tests.results import train_result


def tiny(seed: int = 0, *extra: str, population: int = 2, per_gen: int = 1, gens: int = 1,
         workers: int = 1) -> cfg.RunConfig:
    return cfg.override(cfg.preset("smoke"), [
        f"seed={seed}", "task.num_envs=32", "task.episode_length=100", "ppo.horizon=16",
        "ppo.minibatch_size=512", "train.total_steps=2048", "train.fitness_window=1024",
        f"evolution.population={population}", f"evolution.tournaments_per_generation={per_gen}",
        f"evolution.generations={gens}", f"evolution.workers={workers}", *extra])


def check_run(run_dir: Path, expect_failed: int | None = 0) -> list:
    """The invariants of a finished run; returns its records."""
    store = Store.open(run_dir, readonly=True)
    config, records = store.config(), store.agents()
    store.close()
    ev = config.evolution
    by_id = {r.id: r for r in records}
    assert len(records) == selection.total_agents(ev)
    assert len(by_id) == len(records)
    assert [r.created for r in records] == list(range(len(records)))
    assert {r.status for r in records} <= {"done", "failed"}
    if expect_failed is not None:
        assert sum(r.status == "failed" for r in records) == expect_failed
    orders = sorted(r.order for r in records if r.order is not None)
    assert orders == list(range(len(orders)))
    layout = RunLayout(run_dir)
    for r in records:
        genome = Genome.from_json(r.genome_json) if r.status == "done" else None
        if r.created < ev.population:
            assert r.generation == 0 and r.parent_id is None and r.mutation is None
        else:
            # the generation formula, from the agents finished when the child was made
            q = sum(1 for o in records if o.order is not None and o.finished_at <= r.created_at)
            g = selection.generation(q, ev.population, ev.tournaments_per_generation)
            assert r.generation == g + 1
        if r.created >= ev.population and r.parent_id is None:  # random_search: a fresh body
            assert ev.selection == "random_search" and r.mutation == "random"
            assert genome is None or (genome.parent_id is None and genome.mutation == "random")
        elif r.parent_id is not None:
            parent = by_id[r.parent_id]
            assert parent.order is not None and parent.finished_at <= r.created_at
            assert parent.order >= ev.tournaments_per_generation * g  # parent was in the window
            assert genome is None or (genome.parent_id == parent.id
                                      and genome.mutation == r.mutation)
        if r.status == "done":
            assert r.attempts >= 1 and r.fitness is not None and np.isfinite(r.fitness)
            assert r.env_steps >= config.train.total_steps
            for name in ("genome.json", "model.xml", "checkpoint.pt", "curve.json"):
                assert (layout.agent_dir(r.id) / name).is_file(), (r.id, name)
        else:
            assert r.failure
    return records


def lineage_key(records: list) -> list:
    return [(r.id, r.parent_id, r.mutation, r.generation, r.genome_json, r.fitness)
            for r in records]


def test_tiny_evolution_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "run"
    snap = evolve(run, tiny(3, population=3, per_gen=2, gens=1))
    assert (snap.done, snap.failed, snap.created, snap.generation) == (5, 0, 5, 1)
    records = check_run(run)
    assert sum(r.generation == 1 for r in records) == 2
    assert main(["status", str(run), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["counts"] == {"pending": 0, "running": 0, "done": 5, "failed": 0}
    assert summary["engine_running"] is False
    best = summary["best"][0]
    assert best["lineage"][-1] in {r.id for r in records if r.parent_id is None}
    assert main(["status", str(run)]) == 0
    assert "best agents" in capsys.readouterr().out
    with pytest.raises(RunError, match="already holds a run"):
        evolve(run, tiny(3))
    # resuming a finished run changes nothing, trains nothing, and says so
    snap = evolve(run, resume=True)
    assert snap.event == "the run was already finished (5 agents): nothing left to train"
    assert lineage_key(check_run(run)) == lineage_key(records)
    assert main(["evolve", "--run-dir", str(run), "--resume"]) == 0
    assert "the run was already finished (5 agents)" in capsys.readouterr().err


def test_refusals(tmp_path: Path) -> None:
    with EngineLock(RunLayout(tmp_path / "held")), pytest.raises(RunError, match="another engine"):
        evolve(tmp_path / "held", tiny())
    with pytest.raises(RunError, match="no run in"):
        evolve(tmp_path / "empty", resume=True)
    with pytest.raises(ConfigError, match="not evolution.population: set it in the config"):
        evolve(tmp_path / "x", tiny(), execution={"population": 3})  # a new run: no "resumed"
    assert main(["evolve", "--run-dir", str(tmp_path / "y"), "--resume", "--seed", "3"]) == 2
    assert main(["status", str(tmp_path / "nothing")]) == 2
    with pytest.raises(ConfigError):
        from darlei.cli.evolve import parse_gpus
        parse_gpus("0,a")


def test_corrupted_genome_fails_that_agent_only(tmp_path: Path) -> None:
    run = tmp_path / "run"
    config = tiny(1, population=2, per_gen=1, gens=1)
    with Store.create(run, config) as store:
        _insert_initial(store, config)
        bad = store.agents()[1].id
    conn = sqlite3.connect(run / "population.sqlite")
    with conn:
        conn.execute("UPDATE agents SET genome_json = ? WHERE id = ?", ('{"id": "g', bad))
    conn.close()
    evolve(run, resume=True)
    records = check_run(run, expect_failed=1)
    failed = next(r for r in records if r.status == "failed")
    assert failed.id == bad and failed.failure.startswith("GenomeError")
    assert failed.attempts == 1  # a bad genome is final: not retried
    assert records[-1].parent_id != bad and records[-1].status == "done"


def test_a_crashed_attempt_leaves_its_traceback_in_the_agents_crash_log(tmp_path: Path) -> None:
    from darlei.evolution.engine import Engine
    from darlei.execution.executors import Outcome
    from darlei.store.artifacts import CRASH_LOG

    run = tmp_path / "run"
    config = tiny(1, population=2, per_gen=1, gens=1)
    with Store.create(run, config) as store, local_executor(config) as ex:
        _insert_initial(store, config)
        agent = store.agents()[0].id
        store.mark_running(agent, "cpu:0", time.time())
        engine = Engine(run, config, store, ex)
        tb = 'Traceback (most recent call last):\n  File "x.py", line 1\nValueError: boom'
        engine._record(Outcome(agent, "cpu:0", ok=False, error="ValueError: boom (at x.py:1)",
                               retry=True, detail=tb))
        record = store.agents()[0]
        assert record.status == "pending" and record.failed_attempts == 1
    log = (RunLayout(run).agent_dir(agent) / CRASH_LOG).read_text()
    assert "on cpu:0: ValueError: boom (at x.py:1)" in log and log.rstrip().endswith(
        "ValueError: boom")


def test_a_new_run_says_how_far_its_sampling_is(tmp_path: Path) -> None:
    """Sampling P creatures (from 10 x P candidates) took minutes in silence for a large P."""
    seen: list[tuple[int, int]] = []

    def no_executor(config: cfg.RunConfig):
        raise RunError("no executor in this test")

    with pytest.raises(RunError, match="no executor"):
        evolve(tmp_path / "run", tiny(1, population=3), make_executor=no_executor,
               on_sampling=lambda done, total: seen.append((done, total)))
    assert seen[0] == (1, 33) and seen[-1] == (33, 33)  # 30 candidates grown, 3 checked


def _fault_executor(target: str):
    from darlei.execution.executors import LocalExecutor

    return lambda config: LocalExecutor(1, target=f"tests.fault_jobs:{target}")


def test_a_machine_that_keeps_failing_stops_the_run_and_fails_no_body(tmp_path: Path) -> None:
    """Out of memory in every training (a real MuJoCo allocation under a real address-space
    limit): each agent goes back to the queue, and after three faults in a row the run stops
    with a ResourceError; before, each was stored as failed ("MJCF does not compile") and the
    resumed run had nothing to select from."""
    import errno

    from darlei.errors import ResourceError
    from darlei.execution.backoff import MachineFaults

    run = tmp_path / "run"
    events: list[str] = []
    with pytest.raises(ResourceError, match="out of memory.*3 times in a row") as e:
        evolve(run, tiny(1, population=2, gens=1), make_executor=_fault_executor("memory_always"),
               faults=MachineFaults(pause_s=0.05), on_progress=lambda s: events.append(s.event))
    assert e.value.errno == errno.ENOMEM and "Could not allocate memory" in str(e.value)
    assert any("back to the queue, the machine's fault" in ev for ev in events)
    with Store.open(run, readonly=True) as store:
        records = store.agents()
    assert {r.status for r in records} == {"pending"}
    assert sum(r.lost_attempts for r in records) == 3
    assert all(r.failed_attempts == 0 and r.failure is None for r in records)


@pytest.mark.slow
def test_a_machine_fault_is_retried_and_spends_no_retry(tmp_path: Path) -> None:
    from darlei.execution.backoff import MachineFaults

    run = tmp_path / "run"
    evolve(run, tiny(1, population=2, gens=1), make_executor=_fault_executor("memory_once"),
           faults=MachineFaults(pause_s=0.05))
    records = check_run(run)
    assert all(r.lost_attempts == 1 and r.failed_attempts == 0 for r in records)


@pytest.mark.slow
def test_unstable_creatures_fail_without_crashing_the_run(tmp_path: Path) -> None:
    run = tmp_path / "run"
    snap = evolve(run, tiny(2, "task.max_velocity=1e-6", population=2, gens=0))
    assert (snap.done, snap.failed) == (0, 2)
    records = check_run(run, expect_failed=2)
    assert all(r.failure.startswith("SimulationError") and r.attempts == 1 for r in records)
    # with generations left and nothing to select from, the engine stops with a clear error
    with pytest.raises(RunError, match="nothing to select"):
        evolve(tmp_path / "run2", tiny(2, "task.max_velocity=1e-6", population=2, gens=1))


@pytest.mark.slow
def test_same_seed_same_population_and_fitness(tmp_path: Path) -> None:
    a = check_run(evolve_dir(tmp_path / "a", tiny(5, population=3, per_gen=2, gens=2)))
    b = check_run(evolve_dir(tmp_path / "b", tiny(5, population=3, per_gen=2, gens=2)))
    assert lineage_key(a) == lineage_key(b)
    c = check_run(evolve_dir(tmp_path / "c", tiny(6, population=3, per_gen=2, gens=2)))
    assert [r.genome_json for r in c] != [r.genome_json for r in a]


def evolve_dir(run: Path, config: cfg.RunConfig) -> Path:
    evolve(run, config)
    return run


@pytest.mark.slow
def test_worker_killed_mid_training_is_retried(tmp_path: Path) -> None:
    run = tmp_path / "run"
    held: dict = {}

    def make(config: cfg.RunConfig):
        held["ex"] = local_executor(config)
        return held["ex"]

    config = tiny(4, "train.total_steps=16384", population=2, gens=0)
    box: dict = {}
    thread = threading.Thread(target=lambda: box.setdefault(
        "snap", evolve(run, config, make_executor=make)))
    thread.start()
    victim = None
    end = time.time() + 120
    while victim is None and time.time() < end:
        pids = held["ex"].pids() if "ex" in held else {}
        if pids:
            time.sleep(3.0)  # well into training (imports and task built)
            pids = held["ex"].pids()
            if pids:
                live = summarize(run)  # `darlei status` reads the store while the engine runs
                assert live["engine_running"] and live["counts"]["running"] == 1
                victim = next(iter(pids.items()))
                os.kill(victim[1], signal.SIGKILL)
        time.sleep(0.1)
    thread.join(300)
    assert victim is not None and not thread.is_alive()
    records = check_run(run)
    killed = next(r for r in records if r.id == victim[0])
    assert killed.status == "done" and killed.attempts == 2


@pytest.mark.slow
def test_engine_killed_at_random_points_and_resumed(tmp_path: Path) -> None:
    new = tiny_evolve(9)
    ref = tmp_path / "ref"
    subprocess.run([*new, "--run-dir", str(ref)], check=True, capture_output=True, timeout=600)
    expected = lineage_key(check_run(ref))
    run = tmp_path / "run"
    cmd = [*new, "--run-dir", str(run)]
    rng = np.random.default_rng(12)
    # kill once the run has reached a random number of done agents, after a random delay (so
    # kills land mid-training, between trainings and right after a result), then resume
    targets = sorted(int(t) for t in rng.choice(np.arange(1, len(expected)), 3, replace=False))
    seen = []
    for target in targets:
        seen.append(kill_after(cmd, run, target, delay=float(rng.uniform(0.0, 1.5))))
        cmd = resume_command(run)
    proc = subprocess.run(cmd, capture_output=True, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert sum(0 < c["done"] < len(expected) for c in seen) >= 2, seen  # killed mid-run
    records = check_run(run)
    assert lineage_key(records) == expected  # no agent lost, duplicated or decided differently


def test_child_making_rules_without_training(tmp_path: Path) -> None:
    """Tournaments wait for the initial population; an unreadable winner is failed and skipped."""
    from darlei.evolution.engine import Engine
    from darlei.execution.executors import LocalExecutor

    config = tiny(8, population=3, per_gen=2, gens=1)
    result = train_result(fitness=1.0, wall_s=1.0, env_steps=10)
    with Store.create(tmp_path, config) as store:
        _insert_initial(store, config)
        a, b, c = (r.id for r in store.agents())
        engine = Engine(tmp_path, config, store, LocalExecutor(1))  # never submitted to
        store.mark_running(a, "cpu:0")
        store.mark_done(a, dataclasses.replace(result, fitness=5.0))
        assert engine._make_child() is None  # b and c have not finished
        store.mark_running(b, "cpu:0")
        store.mark_failed(b, "SimulationError: blew up")
        store.mark_running(c, "cpu:0")
        store.mark_done(c, result)
        conn = sqlite3.connect(tmp_path / "population.sqlite")
        with conn:  # the fittest agent's stored genome gets corrupted
            conn.execute("UPDATE agents SET genome_json = '[' WHERE id = ?", (a,))
        conn.close()
        child = engine._make_child()
        assert child is not None and child.parent_id == c and child.generation == 1
        assert store.agent(a).status == "failed" and "unreadable" in store.agent(a).failure
        assert store.agent(a).order == 0  # keeps its age
        assert Genome.from_json(child.genome_json).parent_id == c
        second = engine._make_child()
        assert second is not None and second.created == 4 and second.parent_id == c
        assert engine._make_child() is None  # P + T x generations = 5 agents made


def test_close_tournaments_train_their_winner_again_before_it_reproduces(tmp_path: Path) -> None:
    from darlei.evolution.engine import FINALIST_JOB
    from darlei.seeding import derive_seed
    from darlei.store import retrains

    run = tmp_path / "run"
    # every tournament is close (margin 1000): each winner trains once more, then reproduces
    config = tiny(3, "evolution.finalist_seeds=2", "evolution.finalist_margin=1000",
                  population=3, per_gen=2, gens=1)
    snap = evolve(run, config)
    assert (snap.done, snap.failed, snap.created) == (5, 0, 5)
    records = check_run(run)
    with Store.open(run, readonly=True) as store:
        rows = retrains.read(store)
    by_id = {r.id: r for r in records}
    assert rows and {r.status for r in rows} == {"done"}
    assert all(r.seed == derive_seed(3, "finalist", r.agent_id, 1) for r in rows)
    assert all(by_id[r.agent_id].generation == 0 for r in rows)  # the parents, from the window
    for r in rows:  # a full training of the agent's genome, in its own folder
        assert r.env_steps >= config.train.total_steps and np.isfinite(r.fitness)
        out = RunLayout(run).agent_dir(r.agent_id) / "finalist" / f"seed-{r.seed}"
        assert (out / "checkpoint.pt").is_file()
    parents = {r.parent_id for r in records if r.parent_id}
    assert parents <= {r.agent_id for r in rows}  # (seed 3 draws no one-agent tournament)
    assert FINALIST_JOB.format(agent="g0001", seed=7) == "g0001/finalist/7"
    # the paper's default trains no one again
    plain = tmp_path / "plain"
    evolve(plain, tiny(3, population=3, per_gen=2, gens=1))
    with Store.open(plain, readonly=True) as store:
        assert retrains.read(store) == []


@pytest.mark.slow
def test_a_run_killed_while_a_winner_trains_again_resumes_to_the_same_run(tmp_path: Path) -> None:
    from darlei.store import retrains

    new = tiny_evolve(4, "evolution.finalist_seeds=2", "evolution.finalist_margin=1000",
                      generations=1)

    def outcome(run: Path) -> tuple:
        with Store.open(run, readonly=True) as store:
            rows = [(r.agent_id, r.seed, r.status, r.fitness) for r in retrains.read(store)]
        return lineage_key(check_run(run)), rows

    ref = tmp_path / "ref"
    subprocess.run([*new, "--run-dir", str(ref)], check=True, capture_output=True, timeout=600)
    expected = outcome(ref)
    assert expected[1]  # some winner trained again
    run = tmp_path / "run"
    # the initial population done: the first tournament's winner is training again
    seen = kill_after([*new, "--run-dir", str(run)], run, 3, delay=0.3)
    assert seen["done"] == 3
    proc = subprocess.run(resume_command(run), capture_output=True, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert outcome(run) == expected  # nothing lost or decided differently
