"""The corners where a store or a render lost or stranded data (issue #22), each on real files.

A new run's store created on a nearly full disk: the run directory holds a complete store or
none (before, the store was renamed into place while its tables were still in the WAL of the
temporary name: "malformed" forever after). The engine lock with `engine.lock` deleted: every
command that takes it is still refused (before, a second engine started beside the first).
`recover` with the agents' rows zeroed rebuilds the finished ones from their result.json
(before, all came back failed). `render` onto a full disk: exit 75, one line, no partial file
(before: an unplayable film with exit 0, a truncated PNG with exit 2). A store that is not
darlei's, with every command that reads one: one line naming what it is, exit 2, nothing
written (before, tracebacks); a cleanly closed store on a full disk still reads.
Each test here failed on the code before its fix.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import pytest

from darlei import config as cfg
from darlei.cli import EXIT_RESOURCE, main
from darlei.contracts.result import TrainResult
from darlei.io import write_json
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from tests import disk_support
from tests.disk_support import leave_free
from tests.kill_support import tiny_evolve
from tests.render_support import needs_gl


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("darlei: error: "), err
    return lines[0]


# --- a new run's store on a full disk ------------------------------------------------------

@pytest.fixture
def disk(tmp_path):
    """A 1 MiB tmpfs; skipped where this process may not mount one."""
    with disk_support.small_disk(tmp_path, "1m") as mount:
        yield mount


def store_files(run_dir: Path) -> list[str]:
    return sorted(p.name for p in run_dir.glob("population.sqlite*")) if run_dir.exists() else []


def test_a_store_created_on_a_full_disk_is_whole_or_absent(disk):
    config = cfg.preset("smoke")
    outcomes = set()
    for k, free in enumerate(range(0, 160 * 1024, 8 * 1024)):
        run_dir = disk / f"run{k}"
        filler = leave_free(disk, free)
        try:
            Store.create(run_dir, config).close()
            outcomes.add("made")
        except (OSError, sqlite3.Error) as e:  # the full disk, as SQLite or the OS says
            assert "full" in str(e) or "No space" in str(e), e
            outcomes.add("full")
        filler.unlink()
        files = store_files(run_dir)
        if "population.sqlite" in files:  # complete: it reads, with its config
            with Store.open(run_dir, readonly=True) as store:
                assert store.config() == config and store.count() == 0
            with Store.open(run_dir) as store:  # and takes the engine's writes
                assert store.count() == 0
        else:  # nothing stranded: a new run may start here
            assert files == [], files
            Store.create(run_dir, config).close()
        for side in run_dir.glob("population.sqlite.new*"):
            raise AssertionError(f"temporary file left: {side}")
    assert outcomes == {"made", "full"}  # the sweep crossed the point where it fits


def test_evolve_on_a_nearly_full_disk_can_resume(disk, capsys):
    run_dir = disk / "run"
    filler = leave_free(disk, 100 * 1024)
    code, _, err = run(capsys, "evolve", "--preset", "smoke", "--run-dir", str(run_dir),
                       "--json")
    line = one_line(err)
    assert code == EXIT_RESOURCE, line
    filler.unlink()
    assert f"darlei evolve --resume --run-dir {run_dir}" in line
    with Store.open(run_dir, readonly=True) as store:  # the resume it advises can read it
        assert store.config().seed == cfg.preset("smoke").seed
    assert run(capsys, "status", str(run_dir))[0] == 0


# --- the engine lock, with engine.lock deleted ---------------------------------------------

def _hold_lock(run_dir: str, ready, stop) -> None:
    with EngineLock(RunLayout(run_dir)):
        ready.set()
        stop.wait(60)


def files_of(run_dir: Path) -> dict[str, int]:
    """name -> size of the run directory's files (SQLite's -wal and -shm left out: a reader
    makes them)."""
    return {p.name: p.stat().st_size for p in run_dir.iterdir()
            if not p.name.endswith(("-wal", "-shm"))}


def small_run(run_dir: Path) -> None:
    with Store.create(run_dir, cfg.preset("smoke")) as store:
        store.add([AgentRecord(id=f"a{i}", created=i, generation=0, parent_id=None,
                               mutation=None, genome_json="{}", status="pending")
                   for i in range(2)])


@pytest.mark.parametrize("argv", [
    ["evolve", "--resume", "--run-dir", "{run}", "--json"],
    ["noise", "{run}", "--json"],
    ["evaluate", "{run}", "--steps", "1000", "--json"],
    ["recover", "{run}", "--force"],
], ids=lambda a: a[0])
def test_the_lock_holds_without_engine_lock(tmp_path, capsys, argv):
    run_dir = tmp_path / "run"
    small_run(run_dir)
    ctx = mp.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold_lock, args=(str(run_dir), ready, stop))
    proc.start()
    try:
        assert ready.wait(30)
        (run_dir / "engine.lock").unlink()  # what the tester did
        assert EngineLock(RunLayout(run_dir)).held()
        before = files_of(run_dir)
        code, out, err = run(capsys, *(a.format(run=run_dir) for a in argv))
        assert code == 2 and "another engine is running" in one_line(err), err
        assert out == "" and files_of(run_dir) == before  # nothing written
    finally:
        stop.set()
        proc.join(10)
    assert not EngineLock(RunLayout(run_dir)).held()


@pytest.mark.slow
def test_a_second_resume_beside_a_running_engine_is_refused(tmp_path):
    run_dir = tmp_path / "run"
    engine = subprocess.Popen([*tiny_evolve(3, generations=40), "--run-dir", str(run_dir)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        running: list[str] = []
        end = time.time() + 120
        while not running and time.time() < end and engine.poll() is None:
            time.sleep(0.2)
            try:
                with Store.open(run_dir, readonly=True) as store:
                    running = [r.id for r in store.agents("running")]
            except Exception:  # not created yet
                continue
        assert running, "the engine never started a training"
        (run_dir / "engine.lock").unlink()
        second = subprocess.run([sys.executable, "-m", "darlei", "evolve", "--resume",
                                 "--run-dir", str(run_dir), "--json"],
                                capture_output=True, text=True, timeout=120)
        assert engine.poll() is None  # the first engine still runs
        assert second.returncode == 2 and "another engine is running" in one_line(second.stderr)
        assert (run_dir / "agents" / running[0] / "genome.json").is_file()  # not wiped
    finally:
        engine.send_signal(signal.SIGKILL)
        engine.wait(60)


# --- recover rebuilds finished agents from their result files ------------------------------

def trained_run(run_dir: Path, n: int = 8) -> list[AgentRecord]:
    """A run of `n` done agents whose folders hold result.json and checkpoint.pt, as the
    trainer leaves them; genomes of realistic size, so the agents table spans several pages."""
    records = []
    for i in range(n):
        result = TrainResult(fitness=0.5 + i, mean_return=10.0 * i, mean_episode_length=100.0,
                             forward_speed=0.1 * i, env_steps=2048, wall_s=1.5 + i,
                             env_steps_per_s=1000.0, sim_fraction=0.5, learn_fraction=0.4,
                             other_fraction=0.1, unstable_resets=i % 2, mean_reward=0.01 * i,
                             eval_return=float(i), eval_episode_length=50.0, eval_speed=0.2,
                             behaviour="[0.5]")
        folder = run_dir / "agents" / f"a{i}"
        folder.mkdir(parents=True)
        (folder / "genome.json").write_text(f'{{"id": "a{i}", "parent_id": null}}')
        write_json(folder / "result.json", result.summary())
        os.utime(folder / "result.json", (1000.0 + i, 1000.0 + i))
        (folder / "checkpoint.pt").write_bytes(b"weights")
        records.append(AgentRecord(
            id=f"a{i}", created=i, generation=0, parent_id=None, mutation=None,
            genome_json=f'{{"id": "a{i}", "padding": "{"x" * 1500}"}}', status="pending"))
    with Store.create(run_dir, cfg.preset("smoke")) as store:
        store.add(records)
        for i, r in enumerate(records):
            store.mark_running(r.id, "cpu:0")
            assert store.mark_done(r.id, read_result(run_dir, r.id), 1000.0 + i) == i
        return store.agents()


def read_result(run_dir: Path, agent_id: str) -> TrainResult:
    import json

    return TrainResult.from_dict(
        json.loads((run_dir / "agents" / agent_id / "result.json").read_text()))


def zero_agents_pages(db: Path) -> None:
    """Zero every leaf page of the agents table (8 kB and more), as the tester did."""
    from tests.test_store_damage import pages_of

    with sqlite3.connect(db) as conn:
        size = conn.execute("PRAGMA page_size").fetchone()[0]
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    leaves = pages_of(db, "agents")
    assert len(leaves) >= 2
    with db.open("r+b") as f:
        for page in leaves:
            f.seek((page - 1) * size)
            f.write(bytes(size))


def test_recover_rebuilds_done_agents_from_their_result_files(tmp_path, capsys):
    run_dir = tmp_path / "run"
    before = trained_run(run_dir)
    zero_agents_pages(run_dir / "population.sqlite")
    code, out, err = run(capsys, "recover", str(run_dir))
    assert code == 0, err
    assert "8 rebuilt as done from their result.json" in out and "kept as failed" not in out
    with Store.open(run_dir, readonly=True) as store:
        after = store.agents()
    assert [r.id for r in after] == [r.id for r in before]
    for old, new in zip(before, after, strict=True):
        assert new.status == "done" and new.failure is None
        assert new.order == old.order and new.finished_at == old.finished_at
        assert new.result == dataclasses.replace(read_result(run_dir, old.id), curve=())
        assert new.fitness == old.fitness


def test_recover_orders_results_the_index_lost_by_their_files(tmp_path, capsys):
    """Without the order index, the completion orders follow the result files' times."""
    run_dir = tmp_path / "run"
    before = trained_run(run_dir)
    for i, r in enumerate(reversed(before)):  # written in the reverse order
        os.utime(run_dir / "agents" / r.id / "result.json", (2000.0 + i, 2000.0 + i))
    (run_dir / "agents" / "a3" / "result.json").write_text("{not json")
    db = run_dir / "population.sqlite"
    with sqlite3.connect(db) as conn:
        conn.execute("DROP INDEX agents_order")
    conn.close()
    zero_agents_pages(db)
    code, out, err = run(capsys, "recover", str(run_dir))
    assert code == 0, err
    assert "7 rebuilt as done" in out and "1 kept as failed agents" in out
    with Store.open(run_dir, readonly=True) as store:
        after = {r.id: r for r in store.agents()}
    assert after["a3"].status == "failed" and after["a3"].order is None
    done = sorted((r for r in after.values() if r.status == "done"), key=lambda r: r.order)
    assert [r.id for r in done] == ["a7", "a6", "a5", "a4", "a2", "a1", "a0"]
    assert [r.order for r in done] == list(range(7))


# --- a picture or a film onto a full disk --------------------------------------------------

@pytest.fixture(scope="module")
def filmable_run(tmp_path_factory) -> Path:
    """The analysis population's run, its agent g with a checkpoint (an untrained policy)."""
    import dataclasses

    from darlei.rl.checkpoint import save_checkpoint
    from darlei.rl.networks import ActorCritic
    from darlei.tasks.locomotion import LocomotionTask
    from tests.analysis_population import write_run

    run_dir = write_run(tmp_path_factory.mktemp("film") / "run")
    config = cfg.preset("smoke")
    with Store.open(run_dir, readonly=True) as store:
        from darlei.morphology.genome import Genome
        from darlei.morphology.mjcf import to_xml

        xml = to_xml(Genome.from_json(store.agent("g").genome_json), config.morphology)
    task = LocomotionTask(xml, dataclasses.replace(config.task, num_envs=1), seed=0)
    net = ActorCritic(task.obs_dim, task.act_dim, config.ppo)
    task.close()
    (run_dir / "agents" / "g").mkdir(parents=True, exist_ok=True)
    save_checkpoint(run_dir / "agents" / "g" / "checkpoint.pt", net, config, xml, env_steps=0,
                    seed=0)
    return run_dir


@needs_gl
@pytest.mark.parametrize("what", ["--video", "--out"])
def test_render_onto_a_full_disk_leaves_nothing(filmable_run, disk, capsys, what):
    target = disk / "pictures" / ("walk.mp4" if what == "--video" else "still.png")
    target.parent.mkdir()
    filler = leave_free(disk, 16 * 1024)
    code, out, err = run(capsys, "render", str(filmable_run), "--agent", "g", what, str(target),
                         "--seconds", "2", "--width", "320", "--height", "240")
    line = one_line(err)
    assert code == EXIT_RESOURCE, line
    assert "no space left" in line.lower() and str(target) in line
    assert list(target.parent.iterdir()) == []  # no partial file, no hidden one
    assert out == ""
    filler.unlink()  # with space, the same command writes a whole file
    assert run(capsys, "render", str(filmable_run), "--agent", "g", what, str(target),
               "--seconds", "1", "--width", "160", "--height", "120")[0] == 0
    if what == "--video":
        assert iio.imread(target, index=None).shape[0] == 30
    else:
        assert iio.imread(target).shape == (120, 160, 3)


# --- a store that is not darlei's ----------------------------------------------------------

def _sql(*statements: str):
    def change(db: Path) -> None:
        conn = sqlite3.connect(db)
        for statement in statements:
            conn.execute(statement)
        conn.commit()
        conn.close()
    return change


def _zero(db: Path) -> None:
    db.write_bytes(b"")


def _foreign_file(db: Path) -> None:
    db.unlink()
    _sql("CREATE TABLE songs (title TEXT)", "INSERT INTO songs VALUES ('la')")(db)


NOT_DARLEIS = {
    "zero-byte": (_zero, "a zero-byte file, not a darlei store"),
    "foreign": (_foreign_file, "not a darlei store (a SQLite file whose tables are songs)"),
    "no-agents": (_sql("DROP TABLE agents"), "table agents missing"),
    "no-meta": (_sql("DROP TABLE meta"), "table meta missing"),
    "no-column": (_sql("ALTER TABLE agents DROP COLUMN fitness"),
                  "column agents.fitness missing"),
    "text-fitness": (_sql("UPDATE agents SET fitness = 'lots' WHERE id = 'a1'"),
                     "agents.fitness holds text (agent 'a1')"),
    "text-created": (_sql("UPDATE agents SET created = 'first' WHERE id = 'a0'"),
                     "agents.created holds text (agent 'a0')"),
    "bad-version": (_sql("UPDATE meta SET value = 'one' WHERE key = 'schema_version'"),
                    "meta.schema_version holds 'one', not a number"),
}
COMMANDS = {
    "status": ["status", "{run}"],
    "report": ["report", "{run}", "--no-thumbnails", "--out", "{out}"],
    "compare": ["compare", "{run}", "{good}", "--out", "{out}"],
    "report-compare": ["report", "{good}", "--no-thumbnails", "--out", "{out}",
                       "--compare", "{run}"],
    "resume": ["evolve", "--resume", "--run-dir", "{run}", "--json"],
    "noise": ["noise", "{run}", "--json"],
    "evaluate": ["evaluate", "{run}", "--steps", "1000", "--json"],
}


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("good") / "run"
    small_run(run_dir)
    return run_dir


@pytest.mark.parametrize("case", NOT_DARLEIS)
def test_a_store_that_is_not_darleis_is_one_line(tmp_path, capsys, good_run, case):
    make, expected = NOT_DARLEIS[case]
    run_dir = tmp_path / "run"
    small_run(run_dir)
    with sqlite3.connect(run_dir / "population.sqlite") as conn:  # a done agent to read
        conn.execute("UPDATE agents SET status = 'done', 'order' = 0, fitness = 1.0 "
                     "WHERE id = 'a1'")
    conn.close()
    make(run_dir / "population.sqlite")
    before = files_of(run_dir)
    for name, argv in COMMANDS.items():
        out = tmp_path / f"out-{name}"
        code, stdout, err = run(capsys, *(a.format(run=run_dir, good=good_run, out=out)
                                          for a in argv))
        line = one_line(err)
        assert code == 2, (name, line)
        assert expected in line and str(run_dir) in line, (name, line)
        assert not out.exists() and files_of(run_dir) == before, name  # nothing written
        assert "Traceback" not in stdout


def test_status_reads_a_closed_store_on_a_full_disk(disk, capsys):
    """SQLite cannot make the -shm of a read-only WAL connection there ("disk I/O error", which
    status called "cannot be read at all"); a quiet store is read as immutable instead."""
    import json

    run_dir = disk / "run"
    small_run(run_dir)
    assert store_files(run_dir) == ["population.sqlite"]  # cleanly closed: no WAL
    filler = leave_free(disk, 0)
    for shm in (None, 32768):  # no -shm, then a sparse one that a write into would SIGBUS
        if shm is not None:
            with (run_dir / "population.sqlite-shm").open("wb") as f:
                f.truncate(shm)
        code, out, err = run(capsys, "status", str(run_dir), "--json")
        assert code == 0, err
        assert json.loads(out)["counts"]["pending"] == 2
    filler.unlink()


# --- SQLite's -shm on a full ext4 with 1 KiB blocks ----------------------------------------

def _store_writes(run_dir: Path, seed: int) -> str:
    """What the retrains and evaluations of `noise` and `evaluate` write, from a new
    connection: 'written', or the full-disk error it met."""
    from darlei.store import evaluations, retrains

    try:
        with Store.open(run_dir) as store:
            retrains.add_pending(store, [("a0", seed), ("a1", seed)])
            retrains.record(store, "a0", seed, None, "a failure to record")
            evaluations.add_pending(store, [evaluations.EvalKey("a0", "patrol", 1000, seed,
                                                                seed)])
    except (OSError, sqlite3.OperationalError) as e:
        return f"full: {e}"
    return "written"


def in_child(fn, *args) -> tuple[int, str]:
    """(the wait status, what `fn(*args)` returned) with `fn` run in a forked child, so that a
    signal kills the child and not the tests."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no pytest machinery on the way out
        code = 0
        try:
            os.write(write, fn(*args).encode())
        except BaseException:
            code = 1
        os._exit(code)
    os.close(write)
    with os.fdopen(read, "rb") as f:
        said = f.read().decode()
    _, status = os.waitpid(pid, 0)
    return status, said


@pytest.fixture
def small_blocks(tmp_path):
    """A 24 MB ext4 with 1 KiB blocks; skipped without root or a loop device."""
    with disk_support.ext4_disk(tmp_path, 24, 1024) as mount:
        yield mount


def test_store_writes_on_a_full_1k_block_disk_never_die_of_sigbus(small_blocks):
    """SQLite grows its mapped -shm file by writing one byte per 4 KiB page, which on 1 KiB
    blocks leaves three blocks of each page unallocated; the first write into one of them
    through the mapping on a full disk was SIGBUS (exit 135) instead of the full-disk error."""
    run_dir = small_blocks / "run"
    small_run(run_dir)
    outcomes: dict[str, list[int]] = {}
    for seed, free_kib in enumerate([*range(0, 48, 2), *range(48, 224, 16)]):
        filler = leave_free(small_blocks, free_kib * 1024)
        status, said = in_child(_store_writes, run_dir, seed)
        assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, (free_kib, status, said)
        word = said.split(":")[0]
        assert word in ("full", "written"), said
        if word == "full":
            assert any(w in said for w in ("No space", "full", "disk I/O")), said
        outcomes.setdefault(word, []).append(free_kib)
        filler.unlink()
    assert set(outcomes) == {"full", "written"}, outcomes  # the sweep crossed where it fits
    with sqlite3.connect(run_dir / "population.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()


def test_recover_on_a_full_disk_is_the_full_disk_line(disk, capsys):
    """It said the healthy store 'cannot be read at all (disk I/O error)': SQLite could not
    make the store's -shm on the full disk."""
    run_dir = disk / "run"
    small_run(run_dir)
    filler = leave_free(disk, 8 * 1024)  # room for the lock's pid, not for the -shm
    code, out, err = run(capsys, "recover", str(run_dir), "--force")
    line = one_line(err)
    assert code == EXIT_RESOURCE and "full" in line and "free space" in line, line
    assert "cannot be read" not in line and out == ""
    filler.unlink()
    assert run(capsys, "recover", str(run_dir), "--force")[0] == 0  # with room, it rebuilds
    filler = leave_free(disk, 0)  # no room for the lock's pid: the lock is not kept
    assert run(capsys, "recover", str(run_dir), "--force")[0] == EXIT_RESOURCE
    filler.unlink()
    assert not EngineLock(RunLayout(run_dir)).held()
