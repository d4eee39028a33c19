"""The `darlei` command line: one typer app, with each area's commands in its own module.

Exit statuses (docs/evolution.md, "Fault model"):

- 0: done; 2 (EXIT_ERROR): bad input, a usage error, a damaged or foreign file; one line
  `darlei: error: ...` on stderr, never a traceback.
- 75 (EXIT_RESOURCE, EX_TEMPFAIL of sysexits.h): the machine ran out of something the command
  needs (a full disk or quota, memory, threads, file descriptors: `darlei/faults.py`); one
  line saying what to do ("free space and run `darlei evolve --resume --run-dir ...`"). The
  store stays consistent: every change is one transaction.
- 141: stdout closed by its reader (`| head -1`), quietly; 130: interrupted (Ctrl-C); 143 and 129: SIGTERM and SIGHUP, which end a command as Ctrl-C
  does (what was kept, how to go on), with 128 + the signal's number as shells report it.

The errors of the machine (a full disk, a damaged SQLite file, a store locked by another
program) are caught here, at the boundary, because they can surface from any write; every other
exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import os
import signal
import sqlite3
import sys
from pathlib import Path

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals that stop a command as Ctrl-C does: a KeyboardInterrupt while it runs."""


def _stopped_by(signum: int) -> str:
    """'interrupted' (Ctrl-C), 'terminated by SIGTERM', 'terminated by SIGHUP'."""
    return "interrupted" if signum == signal.SIGINT else (
        f"terminated by {signal.Signals(signum).name}")


def _say(line: str) -> None:
    """A last line on stderr; a terminal that hung up (SIGHUP) cannot take it, and that is
    no reason for a traceback."""
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


def _quiet_interrupt(signum: int, frame: object) -> None:
    """Ctrl-C (or SIGTERM, SIGHUP) while the command line loads its modules or shuts down: no
    traceback."""
    _say(f"darlei: {_stopped_by(signum)}")
    _kill_children()
    os._exit(128 + signum)


def _kill_children() -> None:
    """SIGKILL this process's child processes (Linux): a helper that a library's import starts
    (`import glfw`, which `import mujoco` does, runs one to read GLFW's version) would otherwise
    print a BrokenPipeError traceback once this process is gone."""
    try:
        tasks = os.listdir(f"/proc/{os.getpid()}/task")
        pids = {int(p) for t in tasks
                for p in Path(f"/proc/{os.getpid()}/task/{t}/children").read_text().split()}
    except (OSError, ValueError):
        return
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)


# Installed before the heavy imports below (torch, MuJoCo, typer, rich take seconds); `main`
# puts a KeyboardInterrupt back while a command runs (`_interrupt`), and this one after it.
for _signum in STOP_SIGNALS:
    signal.signal(_signum, _quiet_interrupt)

# Before torch is imported anywhere: idle OpenMP workers that spin stall the simulator threads
# and other processes by 10-30x on a small CPU; passive waiting bounds that.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import typer  # noqa: E402 - after the SIGINT handler and OMP_WAIT_POLICY above

from darlei import faults  # noqa: E402
from darlei.cli.common import Interrupted  # noqa: E402
from darlei.cli.help import Typer, add_version  # noqa: E402
from darlei.errors import (  # noqa: E402
    DarleiError,
    ResourceError,
    not_utf8,
    one_line,
    utf8_refusal,
)
from darlei.threads import quiet_full_disk_in_threads  # noqa: E402

EXIT_ERROR = 2
EXIT_RESOURCE = 75
EXIT_INTERRUPTED = 130
EXIT_CLOSED_PIPE = 128 + signal.SIGPIPE
"""stdout was closed by its reader (`darlei status R | head -1`): nothing to say, and the
status a command killed by SIGPIPE reports."""

app = Typer(
    name="darlei",
    help="Evolve UNIMAL creatures: each body learns to walk by PPO in parallel MuJoCo simulations.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = Typer(help="Measure throughput against the physical ceiling and a peer.",
                  no_args_is_help=True)
app.add_typer(bench_app, name="bench")
add_version(app)

# Each module defines register(app, bench_app); listed in the order of `darlei --help`.
COMMAND_MODULES = [
    "darlei.cli.morphology",
    "darlei.cli.config_cmd",
    "darlei.cli.sim",
    "darlei.cli.train",
    "darlei.cli.evolve",
    "darlei.cli.noise",
    "darlei.cli.evaluate",
    "darlei.cli.analysis",
    "darlei.cli.compare",
    "darlei.cli.sweep",
    "darlei.cli.recover",
]

for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app, bench_app)

SIMULATING = {"sample", "mutate", "train", "play", "evolve", "noise", "evaluate", "sweep",
              "bench"}
"""Commands that import MuJoCo to simulate, which `import mujoco` fails on a MUJOCO_GL value it
does not know; report and render leave pictures out or say it themselves."""

_FULL_ERRNOS = {errno.ENOSPC, errno.EDQUOT}
_PATH_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR,
                errno.EEXIST, errno.ENAMETOOLONG}
_SQLITE_FULL, _SQLITE_CORRUPT, _SQLITE_NOTADB, _SQLITE_IOERR = 13, 11, 26, 10
_SQLITE_MACHINE = {  # primary result code -> what it means for the user
    3: "permission denied", 5: "the store is locked by another program",
    6: "the store is locked by another program", 8: "the store cannot be written (read-only)",
    10: "a disk I/O error", 14: "the store file cannot be opened",
}


def run_dir_of(argv: list[str]) -> Path | None:
    """The run directory a command line names (`--run-dir`/`-o` of evolve, the first argument
    of status, report, recover, noise and evaluate), or None."""
    for i, arg in enumerate(argv):
        if arg.startswith("--run-dir="):
            return Path(arg.split("=", 1)[1])
        if arg in ("--run-dir", "-o") and argv[:1] == ["evolve"] and i + 1 < len(argv):
            return Path(argv[i + 1])
    if argv[:1] in (["status"], ["report"], ["recover"], ["noise"], ["evaluate"]):
        rest = [a for a in argv[1:] if not a.startswith("-")]
        return Path(rest[0]) if rest else None
    return None


def _disk_full(run_dir: Path | None) -> bool:
    """Whether the disk of the run directory (or of the working directory) has under 1 MiB
    free: SQLite reports a full disk as an I/O error when its shared-memory file cannot grow."""
    path = run_dir if run_dir is not None and run_dir.exists() else Path.cwd()
    try:
        st = os.statvfs(path)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 2**20


def _next_step(argv: list[str], run_dir: Path | None) -> str:
    """A run that has a store is finished by resuming it; anything else is run again."""
    if argv[:1] == ["evolve"] and run_dir is not None and (run_dir / "population.sqlite").is_file():
        return f"run `darlei evolve --resume --run-dir {run_dir}`"
    return "run the command again"


def _sqlite_code(error: sqlite3.Error) -> int | None:
    code = getattr(error, "sqlite_errorcode", None)  # Python >= 3.11
    if code is not None:
        return code & 0xFF
    text = str(error).lower()
    for needle, primary in (("disk is full", _SQLITE_FULL), ("malformed", _SQLITE_CORRUPT),
                            ("not a database", _SQLITE_NOTADB), ("locked", 5),
                            ("readonly", 8), ("disk i/o", 10), ("unable to open", 14)):
        if needle in text:
            return primary
    return None


def machine_error(error: BaseException, argv: list[str]) -> tuple[str, int] | None:
    """(one-line message, exit status) for an error of the machine, or None for a bug."""
    run_dir = run_dir_of(argv)
    code = 0 if isinstance(error, sqlite3.DatabaseError) else faults.machine_errno(error)
    if code in _FULL_ERRNOS:
        if isinstance(error, ResourceError):
            text = str(error)
        else:
            target = getattr(error, "filename", None) or run_dir
            where = f" writing {target}" if target else ""
            text = f"no space left on the disk ({os.strerror(code)}{where})"
        return f"{text}; free space and {_next_step(argv, run_dir)}", EXIT_RESOURCE
    if code:  # memory, threads, descriptors
        text = error if isinstance(error, ResourceError) else faults.resource_error(error)
        return f"{text}; {faults.advice(code)}, and {_next_step(argv, run_dir)}", EXIT_RESOURCE
    if isinstance(error, OSError) and error.errno in _PATH_ERRNOS and error.filename:
        # a path the user gave that the checks before writing missed (darlei/cli/paths.py);
        # without a path it is nobody's input, and a bug
        return f"{os.strerror(error.errno).lower()}: {error.filename}", EXIT_ERROR
    if not isinstance(error, sqlite3.DatabaseError):
        return None
    code = _sqlite_code(error)
    if code == _SQLITE_FULL or (code == _SQLITE_IOERR and _disk_full(run_dir)):
        return (f"the disk is full ({one_line(error)}); the store is unchanged since its last "
                f"completed write: free space and {_next_step(argv, run_dir)}", EXIT_RESOURCE)
    if code in (_SQLITE_CORRUPT, _SQLITE_NOTADB):
        if run_dir is not None and (run_dir / "population.sqlite").is_file():
            from darlei.store import health

            damaged = health.damage_error(run_dir / "population.sqlite", error, run_dir)
            if damaged is not None:
                return str(damaged), EXIT_ERROR
        return f"a damaged SQLite file ({one_line(error)})", EXIT_ERROR
    if code in _SQLITE_MACHINE:
        where = f" in {run_dir}" if run_dir is not None else ""
        return f"{_SQLITE_MACHINE[code]}{where} ({one_line(error)})", EXIT_ERROR
    return None  # SQL that SQLite refuses (SQLITE_ERROR and the like) is a bug


_BOOL_WORDS = {"true", "false", "yes", "no", "on", "off", "1", "0"}


def _usage_line(error: typer.TyperException, args: list[str]) -> str:
    ctx = getattr(error, "ctx", None)
    hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
    message = one_line(error.format_message())
    if "unexpected extra argument" in message and ctx is not None:  # `--resume true`
        flags = {o for p in ctx.command.params if getattr(p, "is_flag", False) for o in p.opts}
        for flag, value in zip(args, args[1:], strict=False):
            if flag in flags and value.lower() in _BOOL_WORDS and f"({value})" in message:
                return f"{flag} is a flag and takes no value: give {flag} alone, without {value}"
    return message + hint


def _in_import(frame: object) -> bool:
    """Whether the interrupted code runs inside an import (a module's top level or a C
    extension's initialisation), following the frame stack across C calls."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):  # type: ignore[attr-defined]
            return True
        frame = frame.f_back  # type: ignore[attr-defined]
    return False


def _interrupter(stopped: list[int]):
    """The handler of STOP_SIGNALS while a command runs: Python's KeyboardInterrupt, which the
    commands handle (the signal noted in `stopped`), except inside an import. A
    KeyboardInterrupt raised in Python code that MuJoCo's pybind11 initialisation calls aborts
    the process (`terminate called after throwing ...`, SIGABRT), and nothing a command could
    clean up exists while a module loads."""

    def interrupt(signum: int, frame: object) -> None:
        stopped.append(signum)
        if _in_import(frame):
            _quiet_interrupt(signum, frame)
        raise KeyboardInterrupt

    return interrupt


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `darlei` script; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    quiet_full_disk_in_threads()  # a full disk is the one exit-75 line, not a thread's trace
    stopped: list[int] = []
    handler = _interrupter(stopped)
    for signum in STOP_SIGNALS:
        signal.signal(signum, handler)
    try:
        code = _run(args, stopped)
    finally:
        for signum in STOP_SIGNALS:
            signal.signal(signum, _quiet_interrupt)
    if code == EXIT_INTERRUPTED and stopped and stopped[0] != signal.SIGINT:
        return 128 + stopped[0]  # the signal's status, as shells report it
    return code


def _run(args: list[str], stopped: list[int]) -> int:
    """The command, with every error a user or the machine can cause as one line (`stopped`:
    the signals that interrupted it)."""
    for arg in args:  # a name the system gave with bytes that are not UTF-8
        if (shown := not_utf8(arg)) is not None:
            _say(f"darlei: error: {utf8_refusal(shown, 'the argument')}")
            return EXIT_ERROR
    try:
        if os.environ.get("MUJOCO_GL") and args[:1] and args[0] in SIMULATING:
            from darlei.render.gl import check_environment

            check_environment()
        code = app(args=args, prog_name="darlei", standalone_mode=False)
    except Interrupted as e:  # Ctrl-C that a command handled: it says what it kept
        text = str(e)
        if stopped and stopped[0] != signal.SIGINT:
            said = _stopped_by(stopped[0])
            text = text.replace("interrupted", said, 1) if "interrupted" in text else (
                f"{said}: {text}")
        _say(f"darlei: {text}")
        return EXIT_INTERRUPTED
    except ResourceError as e:  # the machine ran out of something: exit 75, what to free
        known = machine_error(e, args) or (one_line(e), EXIT_RESOURCE)
        print(f"darlei: error: {known[0]}", file=sys.stderr)
        return known[1]
    except DarleiError as e:
        print(f"darlei: error: {one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except typer.TyperException as e:  # usage errors: a bad option or value
        if type(e).__name__ == "NoArgsIsHelpError":
            e.show()
        else:
            print(f"darlei: error: {_usage_line(e, args)}", file=sys.stderr)
        return e.exit_code
    except (KeyboardInterrupt, typer.Abort):
        code = EXIT_INTERRUPTED
    except SystemExit as e:
        if isinstance(e.__context__, OSError) and e.__context__.errno == errno.EPIPE:
            return EXIT_CLOSED_PIPE  # click's exit on a closed stdout: quiet, as `ls | head`
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except Exception as e:  # the machine's (a disk, memory, a SQLite file), or a bug
        known = machine_error(e, args)
        if known is None:
            raise
        print(f"darlei: error: {known[0]}", file=sys.stderr)
        return known[1]
    if code == EXIT_INTERRUPTED:  # typer turns a KeyboardInterrupt into this exit status
        said = _stopped_by(stopped[0] if stopped else signal.SIGINT)
        _say(f"darlei: {said}{_after_interrupt(args)}")
    return code if isinstance(code, int) else 0


def _after_interrupt(argv: list[str]) -> str:
    """What to do after Ctrl-C: a run with a store is finished by resuming it, a batch of
    retrainings by running it again."""
    run_dir = run_dir_of(argv)
    if argv[:1] == ["evolve"] and run_dir is not None and (run_dir / "population.sqlite").is_file():
        return f"; finish the run with `darlei evolve --resume --run-dir {run_dir}`"
    if argv[:1] == ["noise"] and run_dir is not None and (run_dir / "population.sqlite").is_file():
        return ("; the retrainings that finished are stored: run the same `darlei noise` "
                "again to train the rest")
    return ""


if __name__ == "__main__":
    sys.exit(main())
