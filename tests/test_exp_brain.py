"""benchmarks/exp_brain.py end to end on two tiny real runs of one seed (slow: it trains)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from darlei.evolution.engine import evolve
from tests.test_brain import BRAIN
from tests.test_evolution_engine import tiny

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "exp_brain.py"


@pytest.mark.slow
def test_the_brain_experiment_retrains_resumes_and_reports(tmp_path: Path) -> None:
    evolve(tmp_path / "ind", tiny(3, population=3, per_gen=2, gens=1, workers=2))
    evolve(tmp_path / "brain", tiny(3, *BRAIN, population=3, per_gen=2, gens=1, workers=2))
    cmd = [sys.executable, str(SCRIPT), "retrain", "--brain", str(tmp_path / "brain"),
           "--independent", str(tmp_path / "ind"), "--best", "2", "--seeds", "1",
           "--held-out", "2", "--json", str(tmp_path / "exp.json")]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "16 trainings, 0 done, 16 to go" in first.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert "16 trainings, 16 done, 0 to go" in again.stdout  # resumed: nothing trained twice
    rep = subprocess.run([sys.executable, str(SCRIPT), "report", "--json",
                          str(tmp_path / "exp.json"), "--data", str(tmp_path / "data.json")],
                         capture_output=True, text=True, timeout=600)
    assert rep.returncode == 0, rep.stderr[-2000:]
    data = json.loads((tmp_path / "data.json").read_text())
    s = data["summary"]
    assert set(s["groups"]) == {"brain_best_from_brain", "brain_best_scratch",
                                "independent_best_scratch"}
    assert all(len(g["agents"]) == 2 for g in s["groups"].values())
    assert set(s["held_out"]) == {"final brain zero-shot", "untrained zero-shot", "scratch",
                                  "final brain fine-tuned",
                                  "final brain fine-tuned, fresh exploration"}
    assert all(len(m["agents"]) == 2 for m in s["held_out"].values())
    trainings = data["trainings"]
    zero = [t for t in trainings.values() if t["mode"].endswith("zero-shot")]
    assert len(zero) == 4 and all(t["env_steps"] >= 16_384 for t in zero)
    assert all(t["zero_shot"] is not None for t in trainings.values() if t["mode"] == "from brain")
    assert s["goal_best_ratio"] == pytest.approx(s["groups"]["brain_best_from_brain"]["mean"]
                                                 / s["groups"]["independent_best_scratch"]["mean"])
    assert "goal 3" in rep.stdout


DATA = Path(__file__).resolve().parent.parent / "docs" / "data" / "brain" / "exp_brain-s1.json"


def test_across_seeds_reads_the_committed_data_and_its_spread(tmp_path: Path) -> None:
    """`across` on the committed seed-1 data gives the docs' figures; with a second seed's file
    (seed 1's with its difference moved by 0.2) it gives the spread between seeds."""
    one = subprocess.run([sys.executable, str(SCRIPT), "across", str(DATA)],
                         capture_output=True, text=True, timeout=120)
    assert one.returncode == 0, one.stderr[-2000:]
    assert "1.02" in one.stdout and "0.97" in one.stdout and "0.41" in one.stdout
    assert "one seed: no spread between runs yet (difference +0.046)" in one.stdout
    data = json.loads(DATA.read_text())
    data["summary"]["context"]["seed"] = 2
    data["summary"]["brain_minus_independent"]["mean"] += 0.2
    other = tmp_path / "exp_brain-s2.json"
    other.write_text(json.dumps(data))
    spec = importlib.util.spec_from_file_location("exp_brain", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    over = mod.across([DATA, other])["across"]["difference"]
    assert over["seeds"] == 2
    assert over["mean"] == pytest.approx(0.046 + 0.1, abs=1e-3)
    assert over["se"] == pytest.approx(0.1, abs=1e-9)  # stdev of two values 0.2 apart / sqrt 2
    two = subprocess.run([sys.executable, str(SCRIPT), "across", str(DATA), str(other)],
                         capture_output=True, text=True, timeout=120)
    assert "over 2 seeds: difference +0.146 +- 0.100 (t = 1.46, 1 degrees of freedom)" in two.stdout
    empty = subprocess.run([sys.executable, str(SCRIPT), "across"], capture_output=True,
                           text=True, timeout=120)
    assert empty.returncode == 1 and "no data files given" in empty.stderr
