"""`darlei compare` on real SQLite stores written by hand through the Store API.

Run "tourney" holds the lineage of tests/analysis_population.py with its hand-made genomes, each
done agent trained for 16,384 env steps, finished 10 s after it was created, and g finished
before e (so completion order differs from creation order). A second run of the same name
(another folder) has seed 3, half the steps per agent and only the initial agents and d.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.analysis import compare, compare_report
from darlei.analysis.rundata import RunData, read_run
from darlei.cli import main
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from tests.analysis_population import population
from tests.results import train_result
from tests.test_analysis_report import _chromium, probe_in_chromium

DONE_ORDER = "abcdgehj"  # completion order of the done agents (f fails)


def _write(run: Path, config: cfg.RunConfig, keep: str, steps: int) -> Path:
    hand = [r for r in population() if r.id in keep]
    with Store.create(run, config) as store:
        store.add([AgentRecord(id=r.id, created=r.created, generation=r.generation,
                               parent_id=r.parent_id, mutation=r.mutation,
                               genome_json=r.genome_json, status="pending",
                               created_at=r.created_at) for r in hand])
        index = {r.id: r for r in hand}
        for i in [x for x in DONE_ORDER if x in keep]:
            store.mark_running(i, "cpu:0")
            store.mark_done(i, train_result(fitness=index[i].fitness, env_steps=steps),
                            finished_at=index[i].created_at + 10)
        if "f" in keep:
            store.mark_running("f", "cpu:1")
            store.mark_failed("f", "simulation unstable", finished_at=index["f"].created_at + 10)
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    base = tmp_path_factory.mktemp("cmp")
    smoke = cfg.override(cfg.preset("smoke"), ["evolution.population=3", "evolution.generations=2",
                                               "evolution.tournaments_per_generation=3"])
    half = cfg.set_path(cfg.set_path(smoke, "seed", 3), "train.total_steps", 8192)
    return [_write(base / "one" / "tourney", smoke, "abcdefghj", 16384),
            _write(base / "two" / "tourney", half, "abcd", 8192)]


@pytest.fixture(scope="module")
def page(runs, tmp_path_factory) -> Path:
    return compare_report.build_comparison([read_run(r) for r in runs],
                                    tmp_path_factory.mktemp("out") / "cmp")


def test_per_generation_numbers(runs):
    rows = compare.generation_rows(read_run(runs[0]).records)
    got = [(r.stats.generation, r.stats.best, r.stats.median, r.stats.surviving_ancestors,
            r.stats.topologies, r.env_steps, r.cumulative_env_steps, r.wall_s, r.species)
           for r in rows]
    assert got == [
        (0, 20.0, 10.0, 3, 3, 3 * 16384, 3 * 16384, 12.0, None),
        (1, 15.0, 12.5, 2, 3, 2 * 16384, 5 * 16384, 15.0, None),  # f failed: no steps, ends 1015
        (2, 30.0, 12.0, 2, 3, 3 * 16384, 8 * 16384, 18.0, None),
    ]
    # generation 0: a (a mirror pair), b (three limbs), c (one limb down), the strategies'
    # genome distance as computed by hand in tests/test_analysis_frames.py
    assert rows[0].stats.mean_distance == pytest.approx((1.625 + 2.125 + 2.75) / 3)


def _speciation(run: RunData, threshold: float) -> RunData:
    config = cfg.override(run.config, ["evolution.selection=speciation",
                                       f"evolution.speciation.threshold={threshold}"])
    return dataclasses.replace(run, config=config)


def test_species_of_a_speciation_run(runs, tmp_path):
    run = read_run(runs[0])
    assert compare.species_counter(run) is None  # the aging tournament has no species
    # a threshold below every distance between different bodies: species = distinct bodies in
    # completion order; h (a copy of d) joins d's species and j (a copy of c) joins c's
    tight = compare.species_counter(_speciation(run, 1e-6))
    assert [tight(r) for r in _generations(run)] == [3, 2, 3]  # f failed: in no species
    wide = compare.species_counter(_speciation(run, 1e3))
    assert [wide(r) for r in _generations(run)] == [1, 1, 1]
    (c,) = compare.compare_runs([_speciation(run, 1e-6)])
    assert [row.species for row in c.rows] == [3, 2, 3]
    text = compare_report.build_comparison([run, _speciation(run, 1e-6)], tmp_path / "c").read_text()
    assert text.count("<th>species</th>") == 1  # in the speciation run's table only
    assert "<td>speciation</td>" in text and "<code>evolution.selection</code>" in text


def _generations(run: RunData) -> list[list[AgentRecord]]:
    return [[r for r in run.records if r.generation == g] for g in (0, 1, 2)]


def test_budget_curve_follows_completion_order(runs):
    curve = compare.budget_curve(read_run(runs[0]).records)
    assert [p.agent_id for p in curve] == list(DONE_ORDER)
    assert [p.env_steps for p in curve] == [16384 * k for k in range(1, 9)]
    assert [p.best for p in curve] == [10, 20, 20, 20, 30, 30, 30, 30]
    assert [p.env_steps for p in compare.budget_curve(read_run(runs[1]).records)] \
        == [8192, 16384, 24576, 32768]


def test_best_fitness_at_equal_env_steps(runs):
    curves = [compare.budget_curve(read_run(r).records) for r in runs]
    steps, best = compare.equal_steps(curves)
    assert steps == 32768  # the second run spent the least
    assert best == [20, max(p.best for p in curves[1])]
    assert compare.equal_steps([curves[0], []]) == (None, [None, None])


def test_labels_and_config_differences(runs):
    data = [read_run(r) for r in runs]
    assert compare.wall_time(compare.compare_runs(data)[1]) == 13.0
    assert compare.labels(data) == ["tourney", "tourney (2)"]
    assert compare.config_differences(data) == [("seed", (0, 3)),
                                                ("train.total_steps", (16384, 8192))]
    assert compare.config_differences(data[:1] * 2) == []
    assert compare.selection_of(data[0]) == "aging_tournament"


def test_the_page_is_self_contained(page):
    text = page.read_text()
    for section in ("Runs", "Config differences", "Figures", "Generations"):
        assert f"<h2>{section}</h2>" in text
    refs = re.findall(r'(?:src|href)="([^"#][^"]*)"', text)
    assert len(refs) == 6  # three figures, PNG shown and SVG linked
    for ref in refs:
        assert not re.match(r"^[a-z]+:|^/", ref), f"non-relative link {ref}"
        assert (page.parent / ref).is_file(), f"missing {ref}"
    assert '<h3 id="run-0">tourney</h3>' in text and '<h3 id="run-1">tourney (2)</h3>' in text
    diffs = text.split('<table id="differences">')[1].split("</table>")[0]
    assert "<code>train.total_steps</code></td><td>16384</td><td>8192</td>" in diffs
    first = text.split('<h3 id="run-0">')[1].split("</table>")[0]
    assert "<td class=num>131,072</td>" in first and "<td class=num>18 s</td>" in first
    assert "finished: 9 of 9 agents" in text and "stopped before the end" in text
    assert "<th>species</th>" not in text  # no run here has species


@pytest.mark.skipif(_chromium() is None, reason="chromium is not installed "
                    "(apt-get install -y chromium) - the browser check cannot run")
def test_the_page_opens_in_headless_chromium(page, tmp_path):
    probe = probe_in_chromium(page, tmp_path / "profile")
    assert probe["errors"] == []
    assert [src for src, _, _ in probe["imgs"]] == ["figures/budget.png",
                                                    "figures/generations.png",
                                                    "figures/cycles.png"]
    assert all(complete and width > 300 for _, complete, width in probe["imgs"])


def test_cli_writes_the_page_and_refuses_a_directory_that_is_no_run(runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, runs), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"comparison: {out / 'index.html'}"
    assert (out / "figures" / "budget.svg").is_file()
    assert main(["compare", str(runs[0]), str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"darlei: error: {tmp_path} is not a run directory (no population.sqlite)\n"
    assert main(["compare", str(runs[0]), "--out", str(tmp_path / "one")]) == 0
    assert "note: one run given: compare sets two or more side by side" in capsys.readouterr().err
    page = (tmp_path / "one" / "index.html").read_text()
    assert "Only one run is shown" in page and "configs are identical" not in page


def test_random_search_beside_the_mutation_cycles(tmp_path):
    from tests.analysis_population import write_run

    runs = [read_run(write_run(tmp_path / "aging")), read_run(write_run(tmp_path / "random",
                                                                        fresh=True))]
    text = compare_report.build_comparison(runs, tmp_path / "cmp").read_text()
    assert "random (no parents: every agent at 0 cycles) is drawn as the reference" in text
    assert (tmp_path / "cmp" / "figures" / "cycles.png").is_file()


@pytest.mark.slow
def test_compare_a_real_run(tmp_path, capsys):
    run = tmp_path / "smoke"
    assert main(["evolve", "--preset", "smoke", "--run-dir", str(run), "--json",
                 "--set", "train.total_steps=2048"]) == 0
    capsys.readouterr()
    assert main(["compare", str(run), "--out", str(tmp_path / "cmp")]) == 0
    (c,) = compare.compare_runs([read_run(run)])
    records = c.run.records
    assert sum(r.status == "done" for r in records) == len(c.curve) >= 1
    assert c.rows[-1].cumulative_env_steps == c.curve[-1].env_steps \
        == sum(r.env_steps or 0 for r in records) > 0
    assert 0 < compare.wall_time(c) < 600
    assert [r.stats.generation for r in c.rows] == sorted({r.generation for r in records})
