"""The CLI fault matrix: every command that writes, against each class of bad path or size.

Classes: a file where an output folder goes, an output under a file, a folder this user may not
write, sizes past the machine's memory or any sane bound, absurd durations; and the YAML alias
bomb and a MUJOCO_GL that MuJoCo refuses. Each case must end with exit status 2, exactly one
line `darlei: error: ...` on stderr, no traceback, and nothing written anywhere.

Everything runs through the real entry point on real files: a store made once per module by
`Store.create` (nothing trained; every check comes before a store is read), a genome sampled
once. The read-only cases run in one subprocess without CAP_DAC_OVERRIDE (we run as root,
which ignores mode bits), or as they are for a user who is not root.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.cli import main
from darlei.store.db import Store

REPO = Path(__file__).resolve().parents[1]
HUGE_HORIZON = "ppo.horizon=1000000000"


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    """A run directory (a store, nothing trained), a genome, a checkpoint-free train folder."""
    root = tmp_path_factory.mktemp("faults")
    run = root / "run"
    Store.create(run, cfg.preset("smoke")).close()
    assert main(["sample", "-n", "1", "-s", "1", "-o", str(root / "g"), "--preset", "smoke"]) == 0
    genome = next((root / "g").glob("*.json"))
    return {"root": root, "run": run, "genome": genome}


def tree(*roots: Path) -> dict[str, tuple[int, int]]:
    """Every path under `roots` with its size and modification time (to see nothing changed)."""
    seen: dict[str, tuple[int, int]] = {}
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for name in [*dirnames, *filenames]:
                st = os.lstat(os.path.join(dirpath, name))
                seen[os.path.join(dirpath, name)] = (st.st_size, st.st_mtime_ns)
    return seen


def one_line_error(code: int, err: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err, err
    assert err.startswith("darlei: error: ") and len(err.strip().splitlines()) == 1, err


def commands(w: dict[str, Path], out: str) -> list[list[str]]:
    """Every command that writes, with OUT (a path of the class under test) as its output."""
    run, genome = str(w["run"]), str(w["genome"])
    smoke = ["--preset", "smoke"]
    return [
        ["sample", "-n", "1", "-o", out, *smoke],
        ["mutate", genome, "-o", out, *smoke],
        ["train", genome, "--steps", "64", "--out", out, *smoke],
        ["evolve", "--run-dir", out, "--json", *smoke],
        ["report", run, "--out", out, "--no-thumbnails"],
        ["compare", run, "--out", out],
        ["sweep", "envs", "--out", out, "--creatures", "1", "--steps", "64", *smoke],
        ["sweep", "radius", "--out", out, "--creatures", "1", "--steps", "64", *smoke],
    ]


def file_commands(w: dict[str, Path], out: str) -> list[list[str]]:
    """The commands whose output is one file."""
    return [
        ["render", str(w["genome"]), "--out", out],
        ["bench", "sim", "--out", out, "--seconds", "0.1", "--envs", "4"],
        ["bench", "train", "--out", out, "--steps", "64"],
    ]


def run_dir_commands(run: str) -> list[list[str]]:
    """The commands that add to an existing run directory."""
    return [
        ["evolve", "--run-dir", run, "--resume", "--json"],
        ["noise", run, "--seeds", "1"],
        ["evaluate", run, "--steps", "64", "--tasks", "flat"],
        ["recover", run, "--force"],
    ]


def check_all(capsys, w, tmp_path, argvs: list[list[str]]) -> None:
    before = tree(w["root"], tmp_path)
    for argv in argvs:
        code = main(argv)
        out = capsys.readouterr()
        one_line_error(code, out.err)
        assert tree(w["root"], tmp_path) == before, argv


# --- paths -----------------------------------------------------------------------------------

def test_a_file_where_an_output_folder_goes(world, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "FILE"
    blocker.write_text("a file")
    argvs = commands(world, str(blocker)) + run_dir_commands(str(blocker))
    check_all(capsys, world, tmp_path, argvs)


def test_an_output_under_a_file(world, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocker = tmp_path / "FILE"
    blocker.write_text("a file")
    argvs = (commands(world, str(blocker / "x"))
             + file_commands(world, str(blocker / "x" / "out.png")))
    check_all(capsys, world, tmp_path, argvs)


def test_a_folder_where_an_output_file_goes(world, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "DIR"
    folder.mkdir()
    check_all(capsys, world, tmp_path, file_commands(world, str(folder)))


# --- read-only folders -----------------------------------------------------------------------

_DRIVER = r"""
import contextlib, io, json, sys
from darlei.cli import main
results = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    results.append([code, err.getvalue()])
print(json.dumps(results))
"""


def _unprivileged() -> list[str]:
    """The prefix that runs a command without the power to write read-only folders."""
    if os.geteuid() != 0:
        return []
    capsh = shutil.which("capsh")
    if capsh is None:
        pytest.skip("running as root and capsh (libcap2-bin) is missing: root writes "
                    "read-only folders, so they cannot be tested here")
    return [capsh, "--drop=cap_dac_override", "--", "-c", 'exec "$0" "$@"']


def _read_only(path: Path) -> None:
    for dirpath, dirnames, filenames in os.walk(path):
        for name in [*dirnames, *filenames]:
            p = os.path.join(dirpath, name)
            os.chmod(p, os.stat(p).st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    os.chmod(path, 0o555)


def test_folders_this_user_may_not_write(world, tmp_path):
    prefix = _unprivileged()
    ro = tmp_path / "ro"
    shutil.copytree(world["run"], ro / "run")
    _read_only(ro)
    try:
        probe = subprocess.run([*prefix, sys.executable, "-c",
                                f"open({str(ro / 'probe')!r}, 'w')"], capture_output=True)
        if probe.returncode == 0:
            pytest.skip("this user writes read-only folders even without CAP_DAC_OVERRIDE")
        argvs = (commands(world, str(ro / "new"))
                 + file_commands(world, str(ro / "out.png"))
                 + run_dir_commands(str(ro / "run"))
                 + [["report", str(ro / "run"), "--no-thumbnails"]])  # into RUN_DIR/report
        before = tree(world["root"], tmp_path)
        proc = subprocess.run([*prefix, sys.executable, "-c", _DRIVER, json.dumps(argvs)],
                              capture_output=True, text=True, cwd=tmp_path, timeout=600,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
        assert proc.returncode == 0, proc.stderr
        for argv, (code, err) in zip(argvs, json.loads(proc.stdout), strict=True):
            one_line_error(code, err)
            assert "permission denied" in err, (argv, err)
        assert tree(world["root"], tmp_path) == before
    finally:
        for dirpath, _, _ in os.walk(ro):
            os.chmod(dirpath, 0o755)


def test_a_read_only_run_still_reports_elsewhere(world, tmp_path):
    """Reading is allowed: status of a read-only run, and compare into a writable folder."""
    prefix = _unprivileged()
    ro = tmp_path / "ro"
    shutil.copytree(world["run"], ro / "run")
    _read_only(ro)
    try:
        argvs = [["status", str(ro / "run"), "--json"],
                 ["compare", str(ro / "run"), "--out", str(tmp_path / "cmp")]]
        proc = subprocess.run([*prefix, sys.executable, "-c", _DRIVER, json.dumps(argvs)],
                              capture_output=True, text=True, cwd=tmp_path, timeout=600,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
        assert proc.returncode == 0, proc.stderr
        assert [code for code, _ in json.loads(proc.stdout)] == [0, 0], proc.stdout
        assert (tmp_path / "cmp" / "index.html").is_file()
    finally:
        for dirpath, _, _ in os.walk(ro):
            os.chmod(dirpath, 0o755)


# --- sizes and durations ---------------------------------------------------------------------

def sized(w: dict[str, Path], out: Path) -> list[tuple[list[str], str]]:
    """(command, words its message must hold) for sizes past memory and past any sane bound."""
    genome, run, smoke = str(w["genome"]), str(w["run"]), ["--preset", "smoke"]
    train = ["train", genome, "--steps", "64", "--out", str(out / "t"), *smoke]
    evolve = ["evolve", "--run-dir", str(out / "e"), "--json", *smoke]
    return [
        ([*train, "--set", HUGE_HORIZON], "for the rollout buffers"),
        ([*evolve, "--set", HUGE_HORIZON], "for the rollout buffers"),
        (["sweep", "radius", "--out", str(out / "s"), "--creatures", "1", *smoke, "--set",
          HUGE_HORIZON], "for the rollout buffers"),
        ([*train, "--set", "ppo.hidden_sizes=[100000,10000]"], "ppo.hidden_sizes"),
        ([*train, "--num-envs", "1000000"], "task.num_envs must be <= 262,144"),
        ([*evolve, "--set", "evolution.population=1000000000"], "evolution.population"),
        ([*evolve, "--set", "train.total_steps=10000000000000"], "train.total_steps"),
        (["sample", "--count", "100000000", "-o", str(out / "c")], "--count"),
        (["noise", run, "--seeds", "100000000000"], "--seeds"),
        (["evaluate", run, "--steps", "1e300"], "--steps must be <= 1e+12"),
        (["evaluate", run, "--steps", "64", "--workers", "100000000"], "--workers"),
        (["render", genome, "--out", str(out / "p.png"), "--width", "1000000000"], "--width"),
    ]


def durations(w: dict[str, Path], out: Path) -> list[tuple[list[str], str]]:
    genome, run = str(w["genome"]), str(w["run"])
    evolve = ["evolve", "--run-dir", str(out / "e"), "--json", "--preset", "smoke"]
    return [
        (["report", run, "--out", str(out / "r"), "--seconds", "1e300", "--videos", "1"],
         "--seconds"),
        (["render", genome, "--out", str(out / "p.png"), "--seconds", "1e300"], "--seconds"),
        (["bench", "sim", "--seconds", "1e300"], "--seconds"),
        ([*evolve, "--set", "evolution.job_timeout_s=1e300"], "evolution.job_timeout_s"),
        ([*evolve, "--set", "morphology.settle_time=1e300"], "morphology.settle_time"),
    ]


@pytest.mark.parametrize("cases", [sized, durations], ids=["sizes", "durations"])
def test_sizes_and_durations_are_refused_before_anything_is_written(world, tmp_path, capsys,
                                                                     monkeypatch, cases):
    monkeypatch.chdir(tmp_path)
    before = tree(world["root"], tmp_path)
    for argv, needle in cases(world, tmp_path):
        code = main(argv)
        err = capsys.readouterr().err
        one_line_error(code, err)
        assert needle in err, (argv, err)
        assert tree(world["root"], tmp_path) == before, argv


def test_the_memory_message_holds_the_estimate(world, tmp_path, capsys):
    code = main(["train", str(world["genome"]), "--preset", "smoke", "--out",
                 str(tmp_path / "t"), "--set", HUGE_HORIZON])
    err = capsys.readouterr().err
    one_line_error(code, err)
    assert "ppo.horizon=1,000,000,000 with 64 envs needs ~" in err and " TB " in err, err
    assert "available: lower ppo.horizon or task.num_envs" in err, err


# --- YAML and the environment ----------------------------------------------------------------

BOMB = "\n".join(["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
                 + [f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]" for a, b in zip("abcdefgh",
                                                                               "bcdefghi",
                                                                               strict=True)]
                 + ["task: {num_envs: *i}"])


def test_a_yaml_alias_bomb_is_refused_quickly(world, tmp_path, capsys):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BOMB + "\n")
    flow = "[" + ", ".join(line.split(": ", 1)[1] for line in BOMB.splitlines()[:-1]) + "]"
    for argv in (["config", "--config", str(bomb)],
                 ["config", "--set", f"ppo.hidden_sizes={flow}"],
                 ["config", "--set", f"task.num_envs={flow}"]):
        code = main(argv)
        err = capsys.readouterr().err
        one_line_error(code, err)
        assert len(err) < 400, err  # the value is never printed whole


def test_mujoco_gl_that_mujoco_refuses(world, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    monkeypatch.chdir(tmp_path)
    for argv in (["sample", "-n", "1", "-o", str(tmp_path / "s")],
                 ["train", str(world["genome"]), "--out", str(tmp_path / "t")],
                 ["evolve", "--run-dir", str(tmp_path / "e"), "--json"],
                 ["play", str(tmp_path / "none.pt")]):
        code = main(argv)
        err = capsys.readouterr().err
        one_line_error(code, err)
        assert "MUJOCO_GL='bogus'" in err and "egl, osmesa" in err, err
    assert list(tmp_path.iterdir()) == []


def test_mujoco_gl_bogus_through_the_script(tmp_path):
    """In a fresh process `import mujoco` itself would raise: the check comes before it."""
    proc = subprocess.run([sys.executable, "-m", "darlei", "sample", "-n", "1", "-o",
                           str(tmp_path / "s")], capture_output=True, text=True, cwd=tmp_path,
                          env={**os.environ, "MUJOCO_GL": "bogus", "PYTHONPATH": str(REPO)})
    one_line_error(proc.returncode, proc.stderr)
    assert not (tmp_path / "s").exists()


# --- the pieces ------------------------------------------------------------------------------

def test_the_footprint_counts_what_the_runner_allocates():
    """The rollout part is the buffer's bytes exactly, the network part 4 copies of its
    parameters (weights, gradients, Adam's two moments)."""
    from darlei.rl.footprint import footprint
    from darlei.rl.networks import ActorCritic
    from darlei.rl.storage import RolloutBuffer

    ppo = cfg.override(cfg.preset("smoke"), ["ppo.hidden_sizes=[32,16]"]).ppo
    obs, act, n = 27, 5, 12
    buf = RolloutBuffer(ppo.horizon, n, obs, act, device=torch_cpu())
    fp = footprint(ppo, n, obs, act)
    assert fp.rollout == sum(t.nbytes for t in vars(buf).values() if hasattr(t, "nbytes"))
    net = ActorCritic(obs, act, ppo)
    params = sum(p.numel() for p in net.parameters())
    assert fp.network == 4 * 4 * params


def torch_cpu():
    import torch

    return torch.device("cpu")


def test_check_training_names_the_largest_part():
    from darlei.errors import ConfigError
    from darlei.rl.footprint import check_training

    ppo = cfg.preset("smoke").ppo
    check_training(ppo, 64, have=10**9)  # the smoke preset fits in 1 GB
    with pytest.raises(ConfigError, match=r"ppo.hidden_sizes=\[256,128,64\] needs ~.* for the "
                       r"network .* 2 workers at once\); this machine has 0.0 MB"):
        check_training(ppo, 1, workers=2, have=1)
    with pytest.raises(ConfigError, match=r"^ppo.horizon=60,000 with 1,000 envs needs ~6.0 GB "
                       r"for the rollout buffers"):
        check_training(dataclasses.replace(ppo, horizon=60_000), 1000, have=10**9)
    with pytest.raises(ConfigError, match=r"; cuda:0 has 1.0 MB available"):
        check_training(ppo, 64, have=10**6, where="cuda:0")  # the runner's GPU check
    with pytest.raises(ConfigError, match=r"^task.num_envs must be <= 262,144"):
        check_training(ppo, 300_000, have=10**15)


def test_path_problems(tmp_path):
    from darlei.cli.paths import Output, problem

    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    assert problem(Output(tmp_path / "new" / "deeper", "dir", "--out")) is None
    assert problem(Output(tmp_path / "d", "dir", "--out")) is None
    assert problem(Output(tmp_path / "f", "file", "--out")) is None
    assert "is a file, not a directory" in problem(Output(tmp_path / "f", "dir", "--out"))
    assert "is a directory, not a file" in problem(Output(tmp_path / "d", "file", "--out"))
    assert "which is a file" in problem(Output(tmp_path / "f" / "a" / "b", "dir", "--out"))
    assert "broken symbolic link" in problem(Output(tmp_path / "dangling", "dir", "--out"))
    # loops were described as broken links, and what lies under them as under a file
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    (tmp_path / "self").symlink_to(tmp_path / "self")
    for name in ("a", "self"):
        for kind in ("dir", "file"):
            assert problem(Output(tmp_path / name, kind, "--out")) == (
                f"--out {tmp_path / name} is a loop of symbolic links"), (name, kind)
    assert problem(Output(tmp_path / "a" / "run" / "x", "dir", "--out")) == (
        f"--out {tmp_path / 'a' / 'run' / 'x'} lies under {tmp_path / 'a'}, a loop of "
        "symbolic links")


def test_the_boundary_names_a_path_error_the_checks_missed(tmp_path):
    import errno

    from darlei.cli import EXIT_ERROR, machine_error

    denied = OSError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path / "x"))
    assert machine_error(denied, ["sample"]) == (f"permission denied: {tmp_path / 'x'}",
                                                 EXIT_ERROR)
    assert machine_error(OSError(errno.EACCES, "denied"), []) is None  # no path: a bug


def test_a_closed_stdout_ends_the_command_quietly(world):
    """`darlei status RUN | head -1` exited 1 with nothing said (click's answer to EPIPE); now
    quietly with 141, 128 + SIGPIPE, as a command killed by the closed pipe reports."""
    proc = subprocess.Popen([sys.executable, "-m", "darlei", "status", str(world["run"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 141 and err == b"", err
