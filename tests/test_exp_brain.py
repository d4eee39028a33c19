"""benchmarks/exp_brain.py end to end on two tiny real runs of one seed (slow: it trains)."""

from __future__ import annotations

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
    assert "12 trainings, 0 done, 12 to go" in first.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert "12 trainings, 12 done, 0 to go" in again.stdout  # resumed: nothing trained twice
    rep = subprocess.run([sys.executable, str(SCRIPT), "report", "--json",
                          str(tmp_path / "exp.json"), "--data", str(tmp_path / "data.json")],
                         capture_output=True, text=True, timeout=600)
    assert rep.returncode == 0, rep.stderr[-2000:]
    data = json.loads((tmp_path / "data.json").read_text())
    s = data["summary"]
    assert set(s["groups"]) == {"brain_best_from_brain", "brain_best_scratch",
                                "independent_best_scratch"}
    assert all(len(g["agents"]) == 2 for g in s["groups"].values())
    assert set(s["held_out"]) == {"final brain zero-shot", "untrained zero-shot", "scratch"}
    trainings = data["trainings"]
    zero = [t for t in trainings.values() if t["mode"].endswith("zero-shot")]
    assert len(zero) == 4 and all(t["env_steps"] >= 16_384 for t in zero)
    assert all(t["zero_shot"] is not None for t in trainings.values() if t["mode"] == "from brain")
    assert s["goal_best_ratio"] == pytest.approx(s["groups"]["brain_best_from_brain"]["mean"]
                                                 / s["groups"]["independent_best_scratch"]["mean"])
    assert "goal 3" in rep.stdout
