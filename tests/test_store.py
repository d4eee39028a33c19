"""The population store (real SQLite files) and the run-directory lock."""

from __future__ import annotations

import json
import multiprocessing as mp
import sqlite3
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.errors import RunError
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import SCHEMA_VERSION, Store
from darlei.store.records import AgentRecord, hardware
from tests.results import train_result

RESULT = train_result()


def pending(i: int, parent: str | None = None) -> AgentRecord:
    return AgentRecord(id=f"g{i}", created=i, generation=0 if parent is None else 1,
                       parent_id=parent, mutation=None if parent is None else "grow_limb",
                       genome_json=json.dumps({"id": f"g{i}"}), status="pending", created_at=100.0 + i)


@pytest.fixture
def store(tmp_path: Path) -> Store:
    s = Store.create(tmp_path / "run", cfg.override(cfg.preset("smoke"), ["seed=7"]))
    yield s
    s.close()


def test_create_stores_config_seed_and_schema(store: Store, tmp_path: Path) -> None:
    assert store.config() == cfg.override(cfg.preset("smoke"), ["seed=7"])
    assert store.config().seed == 7
    conn = sqlite3.connect(tmp_path / "run" / "population.sqlite")
    meta = dict(conn.execute("SELECT key, value FROM meta"))
    assert meta["schema_version"] == str(SCHEMA_VERSION)
    assert meta["seed"] == "7"
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert (tmp_path / "run" / "config.yaml").is_file()


def test_create_refuses_existing_run(store: Store, tmp_path: Path) -> None:
    with pytest.raises(RunError, match="already holds a run"):
        Store.create(tmp_path / "run", cfg.preset("smoke"))


def test_open_missing_and_foreign(tmp_path: Path) -> None:
    with pytest.raises(RunError, match="no run in"):
        Store.open(tmp_path)
    (tmp_path / "population.sqlite").write_text("not a database at all" * 100)
    with pytest.raises(RunError, match="not a darlei store"):
        Store.open(tmp_path)


def test_lifecycle_round_trip(store: Store, tmp_path: Path) -> None:
    store.add([pending(0), pending(1), pending(2)])
    assert [r.id for r in store.agents()] == ["g0", "g1", "g2"]
    r = store.mark_running("g1", "cpu:0", 200.0)
    assert (r.status, r.attempts, r.worker, r.started_at) == ("running", 1, "cpu:0", 200.0)
    assert store.mark_done("g1", RESULT, 210.0) == 0
    store.mark_running("g0", "cpu:1")
    store.mark_pending("g0")  # lost with its worker
    store.mark_running("g0", "cpu:1")
    assert store.mark_done("g0", train_result(fitness=2.0, precision="bfloat16",
                                              processor="AMD EPYC 7B13"), 220.0) == 1
    store.mark_running("g2", "cpu:0")
    store.mark_failed("g2", "SimulationError: blew up\nwith a second line")
    done = store.agent("g1")
    assert (done.status, done.order, done.fitness, done.measured("wall_s")) == ("done", 0, 1.5,
                                                                                 2.5)
    assert (done.env_steps, done.measured("unstable_resets"),
            done.measured("sim_fraction")) == (1000, 1, 0.5)
    assert (done.measured("precision"), store.agent("g0").measured("precision")) == (
        "float32", "bfloat16")
    assert (done.measured("processor"), store.agent("g0").measured("processor")) == (
        None, "AMD EPYC 7B13")
    assert hardware(store.agents()) == [
        {"processor": "AMD EPYC 7B13", "precision": "bfloat16", "done": 1},
        {"processor": "not recorded", "precision": "float32", "done": 1}]
    assert store.agent("g0").attempts == 2 and store.agent("g0").order == 1
    failed = store.agent("g2")
    assert failed.failure == "SimulationError: blew up with a second line"
    assert failed.order is None
    assert store.counts() == {"pending": 0, "running": 0, "done": 2, "failed": 1}
    assert [r.id for r in store.agents("done")] == ["g0", "g1"]
    # reopen read-only: the same records
    ro = Store.open(tmp_path / "run", readonly=True)
    assert ro.agents() == store.agents()
    with pytest.raises(RunError, match="read-only"):
        ro.mark_pending("g0")
    ro.close()


def test_finished_agents_cannot_be_recorded_twice(store: Store) -> None:
    store.add([pending(0)])
    store.mark_running("g0", "cpu:0")
    store.mark_done("g0", RESULT)
    with pytest.raises(RunError, match="cannot be updated"):
        store.mark_done("g0", RESULT)
    with pytest.raises(RunError, match="cannot be updated"):
        store.mark_running("g0", "cpu:0")
    assert store.agent("g0").attempts == 1  # the failed update rolled back entirely
    with pytest.raises(sqlite3.IntegrityError):
        store.add([pending(0)])


def test_unknown_agent_and_status(store: Store) -> None:
    with pytest.raises(RunError, match="no agent"):
        store.agent("nope")
    with pytest.raises(RunError, match="unknown agent status"):
        store.agents("walking")


def test_newer_schema_refused_and_missing_columns_added(store: Store, tmp_path: Path) -> None:
    store.add([pending(0)])
    store.close()
    db = tmp_path / "run" / "population.sqlite"
    conn = sqlite3.connect(db)
    conn.execute('ALTER TABLE agents DROP COLUMN "unstable_resets"')  # an older store
    conn.execute('ALTER TABLE agents DROP COLUMN "processor"')  # one of before the CPU kind
    conn.commit()
    conn.close()
    old = Store.open(tmp_path / "run", readonly=True)
    assert old.agent("g0").result is None  # pending: no training finished
    old.close()
    s = Store.open(tmp_path / "run")
    s.mark_running("g0", "cpu:0")
    s.mark_done("g0", train_result(processor="Intel Xeon"))
    got = s.agent("g0").result
    assert got.unstable_resets == 1 and got.processor == "Intel Xeon"
    assert got == train_result(processor="Intel Xeon")  # the one mapping round-trips
    s.close()
    conn = sqlite3.connect(db)
    conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    conn.commit()
    conn.close()
    with pytest.raises(RunError, match="schema 99"):
        Store.open(tmp_path / "run")


def _hold_lock(run_dir: str, ready: mp.Event, stop: mp.Event) -> None:
    with EngineLock(RunLayout(run_dir), "darlei noise"):
        ready.set()
        stop.wait(30)


def test_second_engine_refused_and_lock_released_on_kill(tmp_path: Path) -> None:
    ctx = mp.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold_lock, args=(str(tmp_path), ready, stop))
    proc.start()
    try:
        assert ready.wait(30)
        held_by = f"darlei noise \\(pid {proc.pid}\\)"
        with pytest.raises(RunError, match=f"another engine is running on .*: {held_by} holds"):
            EngineLock(RunLayout(tmp_path)).acquire()
        assert EngineLock(RunLayout(tmp_path)).holder() == f"darlei noise (pid {proc.pid})"
    finally:
        proc.kill()
        proc.join(10)
    with EngineLock(RunLayout(tmp_path)):  # SIGKILL released it
        pass


def test_agent_dir_rejects_paths(tmp_path: Path) -> None:
    layout = RunLayout(tmp_path)
    assert layout.agent_dir("g1") == tmp_path / "agents" / "g1"
    for bad in ("", "..", "a/b"):
        with pytest.raises(RunError):
            layout.agent_dir(bad)


def test_snapshot_reads_one_state_while_the_engine_writes(store: Store, tmp_path: Path) -> None:
    store.add([pending(0), pending(1)])
    with Store.open(tmp_path / "run", readonly=True) as reader:
        with reader.snapshot():
            assert reader.count() == 2
            store.add([pending(2)])  # the engine commits meanwhile
            assert reader.count() == 2 and len(reader.agents()) == 2
            assert sum(reader.counts().values()) == 2
        assert reader.count() == 3 and reader.counts()["pending"] == 3


def test_checkpoints_are_stored_relative_to_the_run_and_read_absolute(tmp_path, monkeypatch):
    """agents.checkpoint held the path relative to the engine's working directory
    ('runs/r/agents/g0/checkpoint.pt'), so `darlei.train(init=run.agents[0].result.checkpoint)`
    from another directory failed. Now the store holds it relative to the run directory and
    every reader gets it absolute; a store written before is read the same way."""
    import dataclasses

    import darlei
    from darlei.rl.checkpoint import save_checkpoint
    from darlei.rl.networks import ActorCritic
    from darlei.tasks.body import quadruped_xml
    from darlei.tasks.locomotion import LocomotionTask

    small = cfg.override(cfg.preset("smoke"), ["task.num_envs=8", "train.total_steps=256",
                                               "train.fitness_window=128", "ppo.horizon=16",
                                               "ppo.minibatch_size=128"])
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    with Store.create(Path("runs/r"), small) as store:
        store.add([pending(0), pending(1)])
        for i in (0, 1):
            folder = Path("runs/r/agents") / f"g{i}"
            folder.mkdir(parents=True)
            task = LocomotionTask(quadruped_xml(), dataclasses.replace(small.task, num_envs=1), 0)
            net = ActorCritic(task.obs_dim, task.act_dim, small.ppo)
            task.close()
            save_checkpoint(folder / "checkpoint.pt", net, small, quadruped_xml(), env_steps=0,
                            seed=0)
            store.mark_running(f"g{i}", "cpu:0")
            store.mark_done(f"g{i}", dataclasses.replace(RESULT, checkpoint=str(
                folder / "checkpoint.pt")))  # as the trainer names it: from the working dir
    with sqlite3.connect("runs/r/population.sqlite") as conn:
        stored = dict(conn.execute('SELECT id, "checkpoint" FROM agents'))
        assert stored == {"g0": "agents/g0/checkpoint.pt", "g1": "agents/g1/checkpoint.pt"}
        # g1 as an older darlei stored it: relative to the engine's working directory
        conn.execute("UPDATE agents SET \"checkpoint\" = 'runs/r/agents/g1/checkpoint.pt' "
                     "WHERE id = 'g1'")
    conn.close()
    monkeypatch.chdir(tmp_path / "elsewhere")
    run = darlei.open_run(tmp_path / "runs" / "r")
    for agent in run.agents:
        path = Path(agent.result.checkpoint)
        assert path.is_absolute() and path.is_file(), path
        assert path == tmp_path / "runs" / "r" / "agents" / agent.id / "checkpoint.pt"
    result = darlei.train(None, small, init=run.agents[1].result.checkpoint)
    assert result.env_steps >= 256
