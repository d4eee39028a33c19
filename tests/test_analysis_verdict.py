"""The verdict of the repeated runs (darlei.analysis.verdict) and its tables command, on a small
committed fixture (tests/data/population_verdict.json: 3 seeds, 2 bodies per group, each body
retrained at its mean -0.1 and +0.1) whose figures are worked out by hand below."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from darlei.analysis import verdict as vd
from darlei.errors import RunError

ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests" / "data" / "population_verdict.json"


def t_p_two_df(t: float) -> float:
    """Two-sided p of Student's t with 2 degrees of freedom, in closed form: the CDF is
    1/2 + t / (2 sqrt(2 + t^2))."""
    return 1 - abs(t) / math.sqrt(2 + t * t)


@pytest.fixture(scope="module")
def printed() -> str:
    out = subprocess.run([sys.executable, "benchmarks/exp_population.py", "tables", str(FIXTURE)],
                         cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout


def row(text: str, start: str) -> str:
    """The first line that starts so (the per-seed table comes before the body lists)."""
    return next(x for x in text.splitlines() if x.startswith(start))


def test_per_seed_groups_and_differences(printed):
    # seed 1: aging 3.1, 2.9 -> 3.0, SE sd(3.1, 2.9) / sqrt 2 = 0.1; random 2.1, 1.9 -> 2.0;
    # aging lineages 3.1, 1.5 -> 2.3 ± 0.8; initial 2.1, 1.5 -> 1.8 ± 0.3
    assert row(printed, "| 1 |") == ("| 1 | 3.000 ± 0.100 | 2.000 ± 0.100 | 2.300 ± 0.800 | "
                                     "2.000 ± 0.100 | 1.800 ± 0.300 | +1.000 ± 0.141 | "
                                     "+0.300 ± 0.806 |")
    assert row(printed, "| 3 |").endswith("| 1.750 ± 0.050 | +0.900 ± 0.141 | +0.400 ± 0.608 |")


def test_across_seeds_mean_se_and_paired_t_test(printed):
    diffs = [1.0, 0.4, 0.9]  # aging minus random search, 2 best, per seed
    mean = sum(diffs) / 3
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2) / math.sqrt(3)
    t = mean / se
    assert (round(mean, 3), round(se, 3), round(t, 2), round(t_p_two_df(t), 3)) \
        == (0.767, 0.186, 4.13, 0.054)
    assert row(printed, "| aging, 2 best - random search, 2 best |") == (
        "| aging, 2 best - random search, 2 best | 3 | +0.767 ± 0.186 | +4.13 | 0.054 | 3 | "
        "+1.00, +0.40, +0.90 |")
    lin = [0.3, 0.0, 0.4]  # the best of the 2 most distinct lineages
    m = sum(lin) / 3
    s = math.sqrt(sum((d - m) ** 2 for d in lin) / 2) / math.sqrt(3)
    assert f"{m:+.3f} ± {s:.3f} | {m / s:+.2f} | {t_p_two_df(m / s):.3f} | 2 |" \
        == "+0.233 ± 0.120 | +1.94 | 0.192 | 2 |"
    assert "+0.233 ± 0.120 | +1.94 | 0.192 | 2 |" in row(
        printed, "| aging, best of 2 lineages - random search, best of 2 lineages |")


def test_groups_that_share_bodies_are_compared_without_them_too(printed):
    # random search's best hold g1 (seed 1) and g4 (seed 3), which the initial 2 best hold too:
    # seed 1 on the rest: c5 1.9 - g3 1.5 = 0.4; seed 2 shares nothing: 2.1 - 1.5 = 0.6;
    # seed 3: c1 2.0 - g5 1.7 = 0.3
    assert row(printed, "| random search, 2 best - initial, 2 best |").endswith(
        "| +0.20, +0.60, +0.15 |")
    unshared = row(printed, "| random search, 2 best - initial, 2 best, unshared bodies |")
    assert unshared.endswith("| 3 | +0.40, +0.60, +0.30 |") and "+0.433 ± 0.088" in unshared
    assert "| 1 | g1 | random search, 2 best; random search, best of 2 lineages; " \
           "initial, 2 best |" in printed
    # aging's best and random search's share no body: no unshared row for them
    assert "aging, 2 best - random search, 2 best, unshared" not in printed


def test_the_json_reads_back_as_written(tmp_path):
    data = json.loads(FIXTURE.read_text())
    v = vd.from_json(data)
    assert vd.to_json(v) == data
    vd.save(v, tmp_path / "v.json")
    assert vd.load(tmp_path / "v.json") == v
    one = vd.with_seed(None, v.seeds[2], preset="population", best=2, seeds_per_body=2)
    assert list(one.seeds) == [2]
    assert list(vd.with_seed(one, v.seeds[1], preset="population", best=2,
                             seeds_per_body=2).seeds) == [1, 2]
    with pytest.raises(RunError, match="2 bodies x 2 seeds"):
        vd.with_seed(one, v.seeds[1], preset="population", best=5, seeds_per_body=3)


def test_one_seed_has_no_between_run_spread():
    v = vd.from_json(json.loads(FIXTURE.read_text()))
    (d,) = vd.comparison(vd.Verdict(v.preset, v.best, v.seeds_per_body, {1: v.seeds[1]}),
                         "aging", "best", "random", "best")
    s = vd.across([d])
    assert s.mean == pytest.approx(1.0) and math.isnan(s.se) and math.isnan(s.p)


def test_a_file_that_is_not_a_verdict_is_refused(tmp_path):
    (tmp_path / "x.json").write_text('{"format": "other"}')
    out = subprocess.run([sys.executable, "benchmarks/exp_population.py", "tables",
                          str(tmp_path / "x.json")], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode != 0 and "not a population verdict" in out.stderr


def test_an_arm_judged_later_joins_its_seed_and_only_its_seeds_compare():
    v = vd.from_json(json.loads(FIXTURE.read_text()))
    sharing = vd.Group(tuple(vd.Body(f"s{i}", f"sharing-s1/s{i}", 3, m + 0.2, (7, 8),
                                     (m - 0.1, m + 0.1), "sharing-s1")
                             for i, m in enumerate((2.6, 2.4))))
    v = vd.with_seed(v, vd.SeedVerdict(1, {"sharing": vd.Arm("sharing-s1", {"best": sharing})}),
                     preset=v.preset, best=v.best, seeds_per_body=v.seeds_per_body)
    assert set(v.seeds[1].arms) == {"aging", "random", "initial", "sharing"}  # the pair kept
    assert set(v.seeds[2].arms) == {"aging", "random", "initial"}
    text = vd.markdown(v)
    # seed 1: sharing 2.6, 2.4 -> 2.5 ± 0.1; aging 3.0 ± 0.1 minus it +0.5 ± 0.141
    assert row(text, "| 1 |").endswith("| 2.500 ± 0.100 | 1.800 ± 0.300 | +1.000 ± 0.141 | "
                                       "+0.300 ± 0.806 | +0.500 ± 0.141 |")
    # seed 2 has no sharing run: its cells are empty, its seeds left out of the comparison
    assert row(text, "| 2 |").endswith("| – | 1.500 ± 0.100 | +0.400 ± 0.141 | +0.000 ± 0.510 | "
                                       "– |")
    assert row(text, "| aging, 2 best - fitness sharing, 2 best |") == (
        "| aging, 2 best - fitness sharing, 2 best | 1 | +0.500 | – | – | 1 | +0.50 |")
