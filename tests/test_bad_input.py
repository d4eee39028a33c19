"""Input a user can give that used to end in a traceback: each is one line and exit status 2.

Everything goes through the real entry point (`darlei.cli.main`) on real files: a genome with
absurd numbers, deeply nested JSON, a checkpoint with a field of the wrong type, a store row with
a status darlei never writes, more envs than the machine has memory for, a run directory under
an existing file, and usage errors.
"""

from __future__ import annotations

import ast
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from darlei import config as cfg
from darlei.cli import main
from darlei.errors import GenomeError, RunError
from darlei.morphology.genome import Genome
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.networks import ActorCritic
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord

REPO = Path(__file__).resolve().parents[1]


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert err.startswith("darlei: error: ") and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err


@pytest.fixture(scope="module")
def genome_text(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("g")
    assert main(["sample", "-n", "1", "-s", "1", "-o", str(out), "--preset", "smoke"]) == 0
    return next(out.glob("*.json")).read_text()


def _write(tmp_path: Path, name: str, data: object) -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


# --- genomes -------------------------------------------------------------------------------

@pytest.mark.parametrize("field, value, needle", [
    ("length", 1e300, "limbs[0].length = 1e+300 is outside [0.01, 10]"),
    ("length", 1e-9, "limbs[0].length"),
    ("limb_radius", 1e300, "genome.limb_radius"),
    ("torso_density", 1e-300, "genome.torso_density"),
    ("gear", 1e300, "joints[0].gear"),
    pytest.param("torso_radius", int("9" * 400), "genome.torso_radius = a huge integer",
                 id="torso_radius-huge-int"),
])
def test_absurd_numbers_are_refused_by_name(tmp_path, capsys, genome_text, field, value, needle):
    data = json.loads(genome_text)
    if field == "length":
        for limb in data["limbs"]:  # every limb, so twins stay mirror images
            limb["length"] = value
    elif field == "gear":
        for limb in data["limbs"]:
            for joint in limb["joints"]:
                joint["gear"] = value
    else:
        data[field] = value
    path = _write(tmp_path, "absurd.json", data)
    one_line_error(*run(capsys, "mutate", str(path), "-o", str(tmp_path / "o"))[::2], needle)


def test_a_genome_mujoco_cannot_compile_is_a_genome_error(genome_text):
    """A genome built in code skips the loader's bounds: the MJCF builder says it in one line."""
    from dataclasses import replace

    from darlei.morphology.mjcf import to_xml

    genome = replace(Genome.from_json(genome_text), torso_density=1e-300, limb_density=1e-300)
    with pytest.raises(GenomeError, match="does not compile in MuJoCo: .*mjMINVAL"):
        to_xml(genome, cfg.preset("smoke").morphology)


@pytest.mark.parametrize("text, needle", [
    ("[" * 100_000 + "]" * 100_000, "nested 100000 levels deep"),
    ('{"limbs": ' + "[" * 5000, "nested 5001 levels deep"),
    ('{"id": ' + "7" * 5000 + "}", "cannot be read"),
    ('{"id": "' + "[" * 50 + '"}', "lacks key"),  # brackets inside a string do not nest
])
def test_deep_and_huge_json_is_one_line(tmp_path, capsys, text, needle):
    path = _write(tmp_path, "deep.json", text)
    one_line_error(*run(capsys, "mutate", str(path), "-o", str(tmp_path / "o"))[::2], needle)


def test_deep_json_through_the_script(tmp_path):
    path = _write(tmp_path, "deep.json", "[" * 100_000 + "]" * 100_000)
    proc = subprocess.run([sys.executable, "-m", "darlei", "mutate", str(path)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.count("\n") == 1 and "nested" in proc.stderr


# --- checkpoints ---------------------------------------------------------------------------

@pytest.mark.parametrize("key, value", [
    ("obs_dim", "seven"), ("obs_dim", 7.5), ("act_dim", -3), ("act_dim", True),
    ("env_steps", None), ("seed", "0"), ("xml", 42), ("config", [1, 2]),
    ("model", {"w": 3}), ("obs_dim", 10**9),
])
def test_checkpoint_fields_of_the_wrong_type(tmp_path, capsys, key, value):
    config = cfg.override(cfg.preset("smoke"), ["ppo.hidden_sizes=[8]"])
    net = ActorCritic(7, 3, config.ppo)
    path = save_checkpoint(tmp_path / "c.pt", net, config, "<mujoco/>", env_steps=5, seed=1)
    data = torch.load(path, weights_only=True)
    data[key] = value
    torch.save(data, path)
    one_line_error(*run(capsys, "play", str(path))[::2], f"{key} must be")


# --- the store -----------------------------------------------------------------------------

def _agent(i: int, genome: str) -> AgentRecord:
    return AgentRecord(id=f"g{i:04d}", created=i, generation=0, parent_id=None, mutation=None,
                       genome_json=genome, status="pending", created_at=1.0 + i)


def test_unknown_status_in_the_store(tmp_path, capsys, genome_text):
    run_dir = tmp_path / "run"
    with Store.create(run_dir, cfg.preset("smoke")) as store:
        store.add(_agent(i, genome_text) for i in range(3))
    with sqlite3.connect(run_dir / "population.sqlite") as conn:
        conn.execute("UPDATE agents SET status = 'zombie' WHERE id = 'g0001'")
    conn.close()
    for argv in (["status", str(run_dir)], ["status", str(run_dir), "--json"]):
        code, out, err = run(capsys, *argv)
        one_line_error(code, err, "'g0001'", "'zombie'")
        assert out == ""
    with Store.open(run_dir, readonly=True) as store, pytest.raises(RunError, match="zombie"):
        store.counts()


# --- resources -----------------------------------------------------------------------------

def test_more_envs_than_memory(tmp_path, capsys, genome_text):
    path = _write(tmp_path, "g.json", genome_text)
    code, out, err = run(capsys, "train", str(path), "--preset", "smoke", "--num-envs",
                         "1000000000", "--steps", "64", "--out", str(tmp_path / "t"))
    one_line_error(code, err, "task.num_envs", "1,000,000,000", "GB", "available")
    assert not (tmp_path / "t" / "checkpoint.pt").exists()


def test_an_evolution_past_memory_is_refused_before_anything_is_written(tmp_path, capsys):
    run_dir = tmp_path / "run"
    code, _, err = run(capsys, "evolve", "--preset", "smoke", "--run-dir", str(run_dir),
                       "--json", "--set", "task.num_envs=30000000")
    one_line_error(code, err, "30,000,000 envs", "for 2 workers at once", "available")
    assert not run_dir.exists()


def test_memory_estimate_is_near_the_measured_size():
    """A persistent batch of 2,000 worlds: the estimate is within 4x of the resident memory."""
    import mujoco
    from mujoco import batch as mjbatch

    from darlei.sim.mujoco_cpu import world_bytes

    model = mujoco.MjModel.from_xml_path(str(REPO / "darlei" / "assets" / "quadruped.xml"))

    def rss() -> int:
        text = Path("/proc/self/status").read_text()
        return int(text.split("VmRSS:")[1].split()[0]) * 1024

    n = 2000
    before = rss()
    batch = mjbatch.Batch(model, n, 1, persistent=True)
    batch.reset()
    measured = (rss() - before) / n
    del batch
    estimate = world_bytes(model, persistent=True)
    assert measured / 4 < estimate < measured * 4, (estimate, measured)


# --- run directories -----------------------------------------------------------------------

def test_run_dir_under_an_existing_file(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("a file")
    code, _, err = run(capsys, "evolve", "--run-dir", str(blocker / "run"), "--preset", "smoke",
                       "--json")
    one_line_error(code, err, "lies under", "which is a file, not a directory")
    with pytest.raises(RunError, match="is an existing file"):
        Store.create(blocker, cfg.preset("smoke"))
    with pytest.raises(RunError, match="is an existing file"):
        EngineLock(RunLayout(blocker / "deeper" / "run")).acquire()


# --- usage errors --------------------------------------------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["sample", "--count", "0"], "--count"),
    (["sample", "--bogus"], "--bogus"),
    (["nope"], "nope"),
    (["mutate"], "genome_file"),
])
def test_usage_errors_are_one_line(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    one_line_error(code, err, needle, "--help")


# --- import arrows -------------------------------------------------------------------------

def _imports(path: Path, package: str) -> set[str]:
    """Modules of `package` that `path` imports, at module level or inside functions."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == package:
                found |= {f"{package}.{a.name}" for a in node.names}
            elif node.module.startswith(package + "."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith(package + ".")}
    return found


def test_no_import_cycle_in_morphology():
    package = "darlei.morphology"
    folder = REPO / "darlei" / "morphology"
    graph = {f"{package}.{p.stem}": _imports(p, package) for p in folder.glob("*.py")}

    def visit(node: str, path: list[str]) -> None:
        for nxt in graph.get(node, ()):
            assert nxt not in path, " -> ".join([*path, nxt])
            visit(nxt, [*path, nxt])

    for start in graph:
        visit(start, [start])
    assert "darlei.morphology.validate" not in graph["darlei.morphology.mjcf"]
    for name in ("darlei.morphology.mjcf", "darlei.morphology.validate"):  # each one first
        proc = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True,
                              text=True, cwd=REPO)
        assert proc.returncode == 0, proc.stderr


def test_a_path_that_is_not_utf8_is_refused_up_front(tmp_path, capsys):
    """`--run-dir $'runs/bad\\xff\\xfename'` was accepted, then every training failed three
    times (UnicodeEncodeError in the TensorBoard writer) and `darlei report` on it was a
    traceback: darlei writes its paths into UTF-8 text (logs, configs, reports)."""
    import os

    import darlei
    from darlei.errors import ConfigError
    from tests.analysis_population import write_run

    bad = Path(os.fsdecode(bytes(tmp_path) + b"/bad\xff\xfename"))
    code, _, err = run(capsys, "evolve", "--run-dir", str(bad), "--preset", "smoke", "--json")
    one_line_error(code, err, "not valid UTF-8", "bad\\xff\\xfename")
    assert not bad.exists()
    with pytest.raises(ConfigError, match="not valid UTF-8"):
        darlei.evolve(bad, "smoke")
    with pytest.raises(ConfigError, match="not valid UTF-8"):
        darlei.train(None, "smoke", out=bad)
    assert not bad.exists()
    write_run(bad)  # a run an older darlei made under such a name
    for argv in (["report", str(bad), "--no-thumbnails"], ["status", str(bad)]):
        code, _, err = run(capsys, *argv)
        one_line_error(code, err, "not valid UTF-8")
