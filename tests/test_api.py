"""The public API: `darlei.__all__` pinned, `import darlei` light, and a script's whole path
(config, sample, mutate, train, evolve, open_run and its records) on real trainings."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

import darlei

PUBLIC = [
    "AgentRecord", "Checks", "ConfigError", "DarleiError", "EXECUTORS", "Entry", "FITNESS",
    "Genome", "NETWORKS", "Pool", "Run", "RunConfig", "SELECTIONS", "TrainJob", "TrainResult",
    "WORLDS", "World", "__version__",
    "body", "evolve", "film", "make_config", "make_vec_env", "mutate", "open_run", "picture",
    "sample", "train", "train_brain", "zero_shot",
]
SMALL = ["train.total_steps=2048", "train.fitness_window=1024", "task.num_envs=32",
         "ppo.horizon=16", "ppo.minibatch_size=512", "evolution.population=3",
         "evolution.tournaments_per_generation=1", "evolution.generations=1",
         "evolution.workers=1"]


def test_the_public_names_are_pinned_and_resolve() -> None:
    assert darlei.__all__ == PUBLIC
    for name in PUBLIC:
        assert getattr(darlei, name) is not None
    with pytest.raises(AttributeError):
        darlei.no_such_thing  # noqa: B018


def test_import_darlei_loads_neither_torch_nor_mujoco() -> None:
    code = ("import sys, time; t = time.perf_counter(); import darlei; "
            "d = time.perf_counter() - t; "
            "heavy = [m for m in ('torch', 'mujoco', 'numpy', 'ray') if m in sys.modules]; "
            "print(heavy, d)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out[0] == "[]", out
    assert float(out[1]) < 0.5  # tens of milliseconds on a quiet machine


def test_a_script_samples_mutates_trains_evolves_and_reads(tmp_path, capsys) -> None:
    config = darlei.make_config("smoke", overrides=SMALL)
    bodies = darlei.sample(3, seed=2, config=config)
    assert [g.id for g in bodies] == [g.id for g in darlei.sample(3, seed=2, config=config)]
    child = darlei.mutate(bodies[0], seed=1, config=config)
    assert child.id == f"{bodies[0].id}-m1" and child.mutation
    name, xml = darlei.body(child, config=config)
    assert name == child.id and "<mujoco" in xml
    result = darlei.train(child, config, seed=0, out=tmp_path / "one")
    assert isinstance(result, darlei.TrainResult) and result.env_steps == 2048
    assert (tmp_path / "one" / "checkpoint.pt").is_file()

    capsys.readouterr()
    seen = []
    run = darlei.evolve(tmp_path / "run", config, on_progress=seen.append)
    lines = capsys.readouterr().err.splitlines()  # progress by default, on_progress as well
    assert sum(" done: fitness " in line for line in lines) == 4, lines
    assert any(line.startswith("  progress: ") and " agents, " in line and "ETA" in line
               for line in lines), lines
    assert seen and seen[-1].finished == 4
    assert run.status().startswith("finished")
    assert [a.status for a in run.agents] == ["done"] * 4
    best = run.best(2)
    assert best[0].fitness >= best[1].fitness
    kid = run.agents[-1]
    assert [a.id for a in run.lineage(kid.id)] == [kid.parent_id, kid.id]
    curve = run.curve(kid.id)
    assert curve and curve[-1]["env_steps"] == 2048
    rows = run.measures()
    assert rows[0]["fitness"] == run.agents[0].fitness and "forward_speed" in rows[0]
    frame = run.dataframe()
    assert list(frame.index) == [a.id for a in run.agents]
    assert math.isclose(frame.loc[kid.id, "fitness"], kid.fitness)
    again = darlei.evolve(tmp_path / "run", resume=True, progress=False)  # nothing left
    assert capsys.readouterr().err == ""
    assert [a.fitness for a in again.agents] == [a.fitness for a in run.agents]
    with pytest.raises(darlei.ConfigError, match="--executor must be one of"):
        darlei.evolve(tmp_path / "other", config, executor="slurm")


def test_an_existing_run_is_refused_in_the_callers_own_words(tmp_path, capsys) -> None:
    from darlei.cli import main
    from tests.analysis_population import write_run

    run = write_run(tmp_path / "run")
    with pytest.raises(darlei.DarleiError, match=r"already holds a run \(resume it with "
                                                 r"resume=True\)$"):
        darlei.evolve(run, darlei.make_config("smoke"))
    assert main(["evolve", "--run-dir", str(run), "--preset", "smoke"]) == 2
    assert capsys.readouterr().err.strip().endswith("(resume it with --resume)")


def test_misuse_of_the_api_is_one_error_of_darleis(tmp_path) -> None:
    """Each was a TypeError, AttributeError or OSError from deep inside (difflib, a dict
    taken for a preset, a string taken for a genome, 200 KB of brackets taken for a path, an
    output that is a file) or, for sample(10**12), a loop for days."""
    (tmp_path / "file").write_text("x")
    misuse = {
        "a preset is a name": lambda: darlei.make_config(5),
        "overrides are": lambda: darlei.make_config("smoke", overrides=[3]),
        "a RunConfig": lambda: darlei.evolve(tmp_path / "r", {"evolution": {"population": 3}}),
        "not valid JSON": lambda: darlei.mutate("x"),
        "a body is": lambda: darlei.train("[" * 100_000 + "]" * 100_000, "smoke"),
        "is a file, not a directory": lambda: darlei.train(None, "smoke", out=tmp_path / "file"),
        "at most 100,000": lambda: darlei.sample(10**12),
        "a whole number": lambda: darlei.sample("3"),
        "not evolution.population": lambda: darlei.evolve(tmp_path / "r2", "smoke",
                                                          execution={"population": 9}),
    }
    for words, call in misuse.items():
        with pytest.raises(darlei.DarleiError) as e:
            call()
        message = str(e.value)
        assert words in message and "\n" not in message and len(message) < 400, message
    assert not (tmp_path / "r").exists() and not (tmp_path / "r2").exists()
    assert list(tmp_path.iterdir()) == [tmp_path / "file"]


def test_sampling_reports_its_progress() -> None:
    """`--set evolution.population=100000` said nothing for minutes while it sampled."""
    seen: list[tuple[int, int]] = []
    darlei.sample(3, seed=1, config="smoke", progress=lambda done, total: seen.append(
        (done, total)))
    assert seen and seen[-1][0] == seen[-1][1]
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert len({t for _, t in seen}) == 1 and seen[-1][1] > 3 * 10  # growth and the checks
