"""The machine's fault matrix: memory limits, descriptor limits, clock jumps, SIGTERM and SIGHUP,
and a full ext4 with 1 KiB blocks, each met by the real commands in subprocesses under real
limits, signals and filesystems.

Every case must end in exactly one line (`darlei: ...` on stderr, no traceback) and an exit
status that says what happened (75: the machine ran out of something; 143 and 129: the
signal), with the run resumable and no agent stored as failed: a fault of the machine is never
a fault of the body. docs/overview.md ("Configs, bad input and faults") lists the matrix.

Slow: each case starts the command line (torch, MuJoCo) several times, most train.
"""

from __future__ import annotations

import os
import resource
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from darlei.store.db import Store
from tests import disk_support
from tests.disk_support import leave_free
from tests.kill_support import resume_command, tiny_evolve
from tests.test_chaos import workers_of
from tests.test_evolution_engine import check_run

DARLEI = [sys.executable, "-m", "darlei"]
REPO = Path(__file__).resolve().parents[1]


def last_line(proc: subprocess.CompletedProcess, code: int) -> str:
    """The one line a fault ends with, checked: `code`, no traceback, nothing else said."""
    err = proc.stderr if isinstance(proc.stderr, str) else proc.stderr.decode()
    assert proc.returncode == code, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("darlei: "), err[-3000:]
    return lines[0]


def nothing_failed(run: Path) -> dict[str, int]:
    """The run's counts, checked to hold no failed agent and to pass SQLite's integrity check."""
    with sqlite3.connect(run / "population.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    with Store.open(run, readonly=True) as store:
        counts = store.counts()
        failures = [(r.id, r.failure) for r in store.agents("failed")]
    assert not failures, failures
    return counts


# --- a full ext4 with 1 KiB blocks ---------------------------------------------------------

@pytest.fixture
def small_blocks(tmp_path):
    with disk_support.ext4_disk(tmp_path, 24, 1024) as mount:
        yield mount


@pytest.mark.slow
def test_commands_that_write_the_store_on_a_full_1k_block_disk(small_blocks):
    """noise, evaluate and evolve --resume died of SIGBUS (exit 135) inside SQLite's writes on
    such a disk with 0-40 KB free; now one line and exit 75, the store intact."""
    from tests.analysis_population import write_run

    run = write_run(small_blocks / "run")
    commands = {
        "noise": ["noise", str(run), "--agents", "best:2", "--seeds", "1", "--json"],
        "evaluate": ["evaluate", str(run), "--agents", "best:1", "--tasks", "patrol",
                     "--steps", "2048", "--json"],
        "resume": ["evolve", "--resume", "--run-dir", str(run), "--json"],
    }
    for free_kib in (0, 8, 32, 96):
        filler = leave_free(small_blocks, free_kib * 1024)
        for name, argv in commands.items():
            proc = subprocess.run([*DARLEI, *argv], capture_output=True, text=True, timeout=300)
            line = last_line(proc, 75)
            assert "disk" in line and "free space" in line, (name, free_kib, line)
        filler.unlink()
    with sqlite3.connect(run / "population.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    assert subprocess.run([*DARLEI, "status", str(run)], capture_output=True,
                          timeout=120).returncode == 0
    assert os.statvfs(small_blocks).f_bavail > 0


# --- memory and descriptor limits ----------------------------------------------------------

def under(limit: int, value: int):
    """A preexec_fn: the child's soft and hard `limit` set to `value`, as `ulimit` sets both."""
    return lambda: resource.setrlimit(limit, (value, value))


def finish(run: Path, first: list[str]) -> None:
    """Without the limit: resume the run (or, when the fault came before its store, run the
    command again); it finishes with no agent failed."""
    again = resume_command(run) if (run / "population.sqlite").exists() else first
    proc = subprocess.run(again, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    check_run(run)


@pytest.mark.slow
@pytest.mark.parametrize("kib", [800_000, 900_000])
def test_an_address_space_limit_fails_no_body(tmp_path, kib):
    """`ulimit -v 900000` stored 6-7 of 8 agents as failed ("MJCF does not compile: ... Could
    not allocate memory", "worker died (exit code 1)"); at 800000 every one, and the run was
    dead. Now the agents wait in the queue and the run stops with one line, exit 75."""
    run = tmp_path / "run"
    cmd = [*tiny_evolve(4, generations=1), "--run-dir", str(run)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          preexec_fn=under(resource.RLIMIT_AS, kib * 1024))
    if proc.returncode != 0 or kib <= 800_000:  # at 900000 a run may fit now and then
        line = last_line(proc, 75)
        assert "out of memory" in line or "no thread could start" in line, line
        assert "ulimit -v`, now" in line and "and run " in line, line
        if (run / "population.sqlite").exists():
            nothing_failed(run)
            assert f"darlei evolve --resume --run-dir {run}" in line
    finish(run, cmd)


@pytest.mark.slow
@pytest.mark.parametrize("kib", [300_000, 600_000, 700_000])
def test_too_little_address_space_for_a_command_is_one_line(tmp_path, kib):
    """`darlei train` where torch's library cannot be mapped (ImportError: failed to map
    segment), Python cannot allocate (MemoryError), or MuJoCo cannot (its compiler): each was
    a traceback."""
    xml = REPO / "darlei" / "assets" / "quadruped.xml"
    proc = subprocess.run([*DARLEI, "train", str(xml), "--preset", "smoke", "--out",
                           str(tmp_path / "t")], capture_output=True, text=True, timeout=300,
                          preexec_fn=under(resource.RLIMIT_AS, kib * 1024))
    line = last_line(proc, 75)
    assert line.startswith("darlei: error: out of memory") and f"now {kib} KiB" in line, line


@pytest.mark.slow
def test_a_descriptor_limit_is_one_line_for_each_command(tmp_path):
    """`ulimit -n 20` (14 for the tiny evolution, which needs fewer): evolve with two workers,
    noise and evaluate were tracebacks (OSError EMFILE); now one line naming the limit, exit
    75, and the run resumes."""
    from tests.analysis_population import write_run

    run = tmp_path / "run"
    cmd = [*tiny_evolve(4, generations=1), "--run-dir", str(run)]
    cmd[cmd.index("--workers") + 1] = "2"
    done = write_run(tmp_path / "done")
    commands = [cmd,
                [*DARLEI, "noise", str(done), "--agents", "best:2", "--workers", "2", "--json"],
                [*DARLEI, "evaluate", str(done), "--agents", "best:2", "--tasks", "patrol",
                 "--steps", "2048", "--workers", "2", "--json"]]
    for argv, fds in zip(commands, (14, 20, 20), strict=True):
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=600,
                              preexec_fn=under(resource.RLIMIT_NOFILE, fds))
        line = last_line(proc, 75)
        assert "too many open files" in line and f"`ulimit -n`, now {fds}" in line, line
    nothing_failed(run)
    finish(run, cmd)
    api = subprocess.run([sys.executable, "-c", API_EMFILE, str(tmp_path / "api")],
                         capture_output=True, text=True, timeout=600,
                         preexec_fn=under(resource.RLIMIT_NOFILE, 14))
    assert api.stdout.strip() == "ResourceError 24 True", api.stdout + api.stderr[-2000:]


API_EMFILE = """
import sys
import darlei
if __name__ == "__main__":
    config = darlei.make_config("smoke", overrides=["evolution.workers=2",
                                                    "evolution.population=3"])
    try:
        darlei.evolve(sys.argv[1], config)
    except darlei.DarleiError as e:  # the API's own error, an OSError with its errno too
        print(type(e).__name__, e.errno, "too many open files" in str(e))
"""


# --- a wall-clock jump ---------------------------------------------------------------------

JUMP = """
import sqlite3, sys, threading, time
real = time.time
offset = [0.0]
time.time = lambda: real() + offset[0]
def jump():  # an hour ahead, once one agent is done and the next trains
    while True:
        time.sleep(0.1)
        try:
            conn = sqlite3.connect(f"file:{sys.argv[1]}/population.sqlite?mode=ro", uri=True)
            done, running = conn.execute("SELECT SUM(status = 'done'), SUM(status = 'running') "
                                         "FROM agents").fetchone()
            conn.close()
        except sqlite3.Error:
            continue
        if done and running:
            offset[0] = 3600.0
            return
threading.Thread(target=jump, daemon=True).start()
from darlei.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.slow
def test_a_wall_clock_jump_kills_no_training(tmp_path):
    """The engine's wall clock jumps an hour ahead mid-run under evolution.job_timeout_s=300
    (before: the trainings in flight were killed as past their limit at once)."""
    run = tmp_path / "run"
    argv = [*tiny_evolve(4, "evolution.job_timeout_s=300", "train.total_steps=8192",
                         generations=1)[3:], "--run-dir", str(run)]
    proc = subprocess.run([sys.executable, "-c", JUMP, str(run), *argv], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    records = check_run(run)
    assert all(r.attempts == 1 for r in records), [(r.id, r.attempts, r.failure)
                                                   for r in records]


# --- SIGTERM and SIGHUP --------------------------------------------------------------------

def stop_while_training(argv: list[str], signum: int) -> tuple[subprocess.CompletedProcess,
                                                                list[int]]:
    """Start `argv`, send it `signum` once one of its workers has trained for a moment; the
    finished process, and the workers it had (checked gone the moment it exited)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end, workers = time.time() + 180, []
    while not workers and proc.poll() is None and time.time() < end:
        time.sleep(0.2)
        workers = workers_of(proc.pid)
    assert workers, "no worker started"
    time.sleep(3.0)  # imports done, training
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()
             and "zombie" not in Path(f"/proc/{w}/status").read_text().lower()]
    assert alive == [], f"workers outlived the command: {alive}"
    return subprocess.CompletedProcess(argv, proc.returncode, out, err), workers


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["TERM", "HUP"])
def test_sigterm_and_sighup_end_a_run_as_ctrl_c_does(tmp_path, signum):
    """Before: evolve, noise and evaluate ended with 143 or 129 and no word, no resume hint,
    and the workers outlived the engine by about 1.5 s."""
    from tests.analysis_population import write_run

    name = signal.Signals(signum).name
    run = tmp_path / "run"
    cmd = [*tiny_evolve(4, "train.total_steps=16384", generations=1), "--run-dir", str(run)]
    proc, _ = stop_while_training(cmd, signum)
    line = last_line(proc, 128 + signum)
    assert name in line and f"darlei evolve --resume --run-dir {run}" in line, line
    nothing_failed(run)
    finish(run, cmd)
    done = write_run(tmp_path / "done")
    for argv in (["noise", str(done), "--agents", "best:1", "--seeds", "1", "--json"],
                 ["evaluate", str(done), "--agents", "best:1", "--tasks", "patrol", "--steps",
                  "200000", "--json"]):
        proc, _ = stop_while_training([*DARLEI, *argv], signum)
        line = last_line(proc, 128 + signum)
        assert name in line and "again" in line, line


@pytest.mark.slow
def test_workers_end_with_a_killed_engine(tmp_path):
    """SIGKILL leaves the engine no word to say; its workers outlived it by about 1.5 s (they
    polled for their parent), now the kernel ends them with it (PR_SET_PDEATHSIG)."""
    run = tmp_path / "run"
    cmd = [*tiny_evolve(4, "train.total_steps=16384", generations=1), "--run-dir", str(run)]
    cmd[cmd.index("--workers") + 1] = "2"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end, workers = time.time() + 180, []
    while len(workers) < 2 and proc.poll() is None and time.time() < end:
        time.sleep(0.2)
        workers = workers_of(proc.pid)
    assert len(workers) == 2
    time.sleep(3.0)
    proc.kill()
    proc.wait(60)
    time.sleep(0.05)  # the kernel's signal, not a poll: the workers are gone at once
    alive = [w for w in workers if Path(f"/proc/{w}").exists()
             and "zombie" not in Path(f"/proc/{w}/status").read_text().lower()]
    assert alive == [], alive
    nothing_failed(run)
    finish(run, cmd)


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.4, 1.2, 2.4, 5.0])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["TERM", "HUP"])
def test_sigterm_and_sighup_while_the_command_starts(tmp_path, signum, delay_s):
    """While torch and MuJoCo load (before a handler of the command's own could run), and
    once training runs: one line and the signal's status, as Ctrl-C there is
    (tests/test_chaos.py)."""
    proc = subprocess.Popen([*DARLEI, "train", str(REPO / "darlei" / "assets" / "quadruped.xml"),
                             "--preset", "smoke", "--set", "train.total_steps=1000000",
                             "--out", str(tmp_path / "t")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    # once training has begun, the bar's last frame stands above the line (as for Ctrl-C)
    said = "\n".join(line for line in err.splitlines() if not line.startswith("train "))
    line = last_line(subprocess.CompletedProcess([], proc.returncode, "", said), 128 + signum)
    assert signal.Signals(signum).name in line, line
