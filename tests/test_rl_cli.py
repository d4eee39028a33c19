"""`darlei train` / `darlei play` error paths: one-line messages and exit status 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from darlei.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    return code, capsys.readouterr().err


def test_train_missing_model(capsys, tmp_path):
    code, err = _run(capsys, "train", str(tmp_path / "none.xml"), "--out", str(tmp_path / "o"))
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1


def test_train_file_that_is_no_model(capsys, tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("just some text")
    code, err = _run(capsys, "train", str(bad))
    assert code == 2 and "neither a genome JSON nor an MJCF" in err


def test_train_bad_preset_and_override(capsys, tmp_path):
    model = tmp_path / "m.xml"
    model.write_text("<mujoco/>")
    code, err = _run(capsys, "train", str(model), "--preset", "demoo")
    assert code == 2 and "did you mean 'demo'" in err
    code, err = _run(capsys, "train", str(model), "--set", "ppo.horizn=3")
    assert code == 2 and "did you mean 'horizon'" in err


def test_train_unavailable_device(capsys, tmp_path):
    model = tmp_path / "m.xml"
    model.write_text("<mujoco/>")
    if torch.cuda.is_available():
        return
    code, err = _run(capsys, "train", str(model), "--device", "cuda")
    assert code == 2 and "CUDA is not available" in err


def test_play_bad_checkpoints(capsys, tmp_path):
    code, err = _run(capsys, "play", str(tmp_path / "none.pt"))
    assert code == 2 and "does not exist" in err
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 100)
    code, err = _run(capsys, "play", str(junk))
    assert code == 2 and "foreign file" in err
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(1)}, other)
    code, err = _run(capsys, "play", str(other))
    assert code == 2 and "not a darlei checkpoint" in err


def test_train_json_prints_the_json_alone(tmp_path):
    """--json: no progress bar on either stream, only the result on stdout (a real process)."""
    quad = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"
    done = subprocess.run(
        [sys.executable, "-m", "darlei", "train", str(quad), "--preset", "smoke", "--steps",
         "256", "--num-envs", "8", "--out", str(tmp_path / "q"), "--json"],
        capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["env_steps"] == 256 and done.stdout.count("\n") == 1
    assert "━" not in done.stderr + done.stdout and "steps/s" not in done.stderr


@pytest.mark.slow
def test_train_then_play_quadruped_and_genome(capsys, tmp_path):
    """End to end on the real task: a 512-step training writes all outputs; play reads them."""
    quad = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"
    out = tmp_path / "q"
    code = main(["train", str(quad), "--preset", "smoke", "--steps", "512", "--num-envs", "16",
                 "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(captured.out)
    for key in ("fitness", "mean_return", "forward_speed", "env_steps", "wall_s",
                "env_steps_per_s", "sim_fraction", "learn_fraction"):
        assert key in result
    assert result["env_steps"] == 512
    assert {p.name for p in out.iterdir()} >= {"checkpoint.pt", "curve.json", "result.json", "tb"}
    code = main(["play", str(out / "checkpoint.pt"), "--episodes", "2", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["episodes"] == 2

    from darlei.config import MorphologyConfig
    from darlei.morphology.sample import sample_genome
    from darlei.seeding import rng

    genome = sample_genome(MorphologyConfig(), rng(0, "test"), "g0")
    gfile = tmp_path / "g0.json"
    gfile.write_text(genome.to_json())
    code = main(["train", str(gfile), "--preset", "smoke", "--steps", "256", "--num-envs", "8",
                 "--out", str(tmp_path / "g"), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["env_steps"] == 256


def test_train_init_starts_from_a_checkpoints_policy(capsys, tmp_path):
    import darlei

    quad = Path(darlei.__file__).parent / "assets" / "quadruped.xml"
    common = ["--preset", "smoke", "--steps", "512", "--num-envs", "32", "--json",
              "--set", "ppo.horizon=16", "--set", "ppo.minibatch_size=512",
              "--set", "train.fitness_window=256"]

    def weights(run: str) -> torch.Tensor:
        ck = torch.load(tmp_path / run / "checkpoint.pt", weights_only=True)
        return ck["model"]["trunk.0.weight"]

    assert main(["train", str(quad), "--out", str(tmp_path / "a"), *common]) == 0
    capsys.readouterr()
    ck = tmp_path / "a" / "checkpoint.pt"
    assert main(["train", str(quad), "--out", str(tmp_path / "b"), "--init", str(ck),
                 "--seed", "1", *common]) == 0
    assert json.loads(capsys.readouterr().out)["inherited_from"] == str(ck)
    assert main(["train", str(quad), "--out", str(tmp_path / "c"), "--seed", "1", *common]) == 0
    capsys.readouterr()
    # one update away from a's policy; a fresh start of the same seed is far from it
    near, far = (weights("b") - weights("a")).norm(), (weights("c") - weights("a")).norm()
    assert near < 0.1 * far, (near, far)
    # a file that is no checkpoint: one line, exit 2
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 64)
    code, err = _run(capsys, "train", str(quad), "--init", str(junk), *common)
    assert code == 2 and "--init" in err and len(err.strip().splitlines()) == 1, err
    code, err = _run(capsys, "train", str(quad), "--init", str(tmp_path / "none.pt"), *common)
    assert code == 2 and "--init" in err and len(err.strip().splitlines()) == 1, err
