"""The run report, from a real SQLite store written through the engine's Store API.

The run has the known lineage of tests/analysis_population.py (with real UNIMAL genomes), one
failed agent and one agent still running, as a crashed run would leave it.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from darlei.analysis import frames
from darlei.analysis.report import build_report
from darlei.analysis.rundata import read_run, status_line
from darlei.render.films import write_video
from darlei.render.report_pictures import make_pictures
from tests.analysis_population import write_run
from tests.render_support import needs_gl


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run = write_run(tmp_path_factory.mktemp("run"))
    # a film made earlier by `darlei render --video` into the agent's folder
    stills = [np.full((48, 64, 3), 40 * i, dtype=np.uint8) for i in range(4)]
    write_video(run / "agents" / "g" / "video.mp4", stills, fps=4)
    return run


@pytest.fixture(scope="module")
def report(run_dir) -> Path:
    run = read_run(run_dir)
    pictures = make_pictures(run, run_dir / "report")
    assert pictures.unavailable is None and not pictures.thumb_errors
    return build_report(run, best_k=5, pictures=pictures)


def test_the_store_holds_the_known_lineage(run_dir):
    recs = read_run(run_dir).records
    assert frames.mutation_cycles(recs)["g"] == 2
    assert frames.mutation_cycles(recs)["k"] == 3
    assert [s.surviving_ancestors for s in frames.generation_stats(recs)] == [3, 2, 2]


def test_a_running_engine_is_seen(run_dir, capsys):
    from darlei.cli import main
    from darlei.store.artifacts import EngineLock, RunLayout

    assert not read_run(run_dir).engine_running
    assert EngineLock(RunLayout(run_dir)).holder() is None
    with EngineLock(RunLayout(run_dir), "darlei noise"):
        run = read_run(run_dir)
        assert run.engine_running and status_line(run).startswith("running (darlei noise")
        assert main(["status", str(run_dir)]) == 0  # names the command, not "engine running"
        out = " ".join(capsys.readouterr().out.split())
        assert "darlei noise (pid" in out and "engine running" not in out


@needs_gl
def test_report_is_a_self_contained_folder(report, run_dir):
    assert report == run_dir / "report" / "index.html"
    text = report.read_text()
    for section in ("Summary", "Figures", "Generations", "Best agents",
                    "Failed and unfinished agents", "Family tree", "Config"):
        assert f"<h2>{section}</h2>" in text
    refs = re.findall(r'(?:src|href)="([^"#][^"]*)"', text)
    assert refs, "the report links nothing"
    for ref in refs:
        assert not re.match(r"^[a-z]+:|^/", ref), f"non-relative link {ref}"
        assert (report.parent / ref).is_file(), f"missing {ref}"
    # every agent appears in the tree with its thumbnail; figures in both formats
    for i in "abcdefghjk":
        assert f'id="agent-{i}"' in text
        assert (report.parent / "thumbs" / f"{i}.png").is_file()
    for stem in ("cycles", "lineages", "generations", "diversity"):
        assert (report.parent / "figures" / f"{stem}.svg").is_file()
    assert "simulation unstable in 60% of the steps" in text
    assert "stopped before the end" in text  # k is still marked running and no engine holds it
    # best table: g first with lineage a -> d -> g
    best = text.split("<h2>Best agents</h2>")[1].split("</table>")[0]
    assert best.index(">g<") < best.index(">b<")
    assert re.search(r"#agent-a.*#agent-d.*#agent-g", best)
    assert 'href="videos/g.mp4"' in best and (report.parent / "videos" / "g.mp4").is_file()


def test_a_report_without_pictures_has_every_figure_and_table_and_says_why(run_dir, tmp_path):
    from darlei.analysis.report import Pictures

    why = "no OpenGL backend works here (tried egl: gone); to get pictures, install them"
    index = build_report(read_run(run_dir), out_dir=tmp_path / "plain", best_k=5,
                         pictures=Pictures(unavailable=why))
    text = index.read_text()
    assert 'id="pictures-note"' in text and why in text
    for section in ("Summary", "Figures", "Generations", "Best agents", "Mutation effects",
                    "Family tree"):
        assert f"<h2>{section}</h2>" in text
    for stem in ("cycles", "lineages", "generations", "diversity", "mutation_effects"):
        assert (index.parent / "figures" / f"{stem}.png").is_file()
    effects = text.split("<h2>Mutation effects</h2>")[1].split("</table>")[0]
    assert "<td>grow_limb</td><td class=num>5</td>" in effects  # d, e, g, h, j (f failed)
    # 5 children of 4 parents (a, b, c, d), child minus parent 1.9 on average
    assert "<td>all</td><td class=num>5</td><td class=num>4</td><td class=num>1.900</td>" \
        in effects
    assert "<img class=" not in text and not (index.parent / "thumbs").exists()
    assert text.count("(no picture)") >= 10  # every agent in the tree, each saying why
    # the film an agent's folder holds is a file, not a picture to draw: it is still linked
    assert 'href="videos/g.mp4"' in text


def test_a_report_without_films_says_why_and_names_the_chips(tmp_path):
    run = read_run(write_run(tmp_path / "run"))
    text = build_report(run, out_dir=tmp_path / "r", thumbnails=False).read_text()
    best = text.split("<h2>Best agents</h2>")[1].split("<h2>")[0]
    assert "No videos in this report" in best and "--videos K" in best
    assert "not filmed" in best and 'href="videos/' not in best
    assert "trained on (chip, precision)" in text and "not recorded, float32" in text
    # a film present: no such note
    with_film = build_report(read_run(_with_film(tmp_path / "run")), out_dir=tmp_path / "f",
                             thumbnails=False).read_text()
    assert "No videos in this report" not in with_film and 'href="videos/g.mp4"' in with_film


def test_the_null_models_beside_the_figures(tmp_path):
    from darlei.store import retrains
    from darlei.store.db import Store
    from tests.results import train_result

    run_dir = write_run(tmp_path / "run")
    fresh = read_run(write_run(tmp_path / "random", fresh=True))
    text = build_report(read_run(run_dir), out_dir=tmp_path / "r", thumbnails=False,
                        compare=[fresh]).read_text()
    # surviving ancestors beside random parents; random search beside the mutation cycles
    assert "<th>with random parents (95 %)</th>" in text and "replayed 200 times" in text
    assert "random (1) (no parents: every agent at 0 cycles) is drawn as the reference" in text
    # no retraining: no noise, no band, and the way to get the retrained comparison
    assert "No neutral band" in text and "The parents are not retrained" in text
    with Store.open(run_dir) as store:  # the parents retrained with 2 seeds each
        seed = store.config().seed
        pairs = [(a, s) for a in ("a", "b", "c", "d") for s in retrains.noise_seeds(seed, a, 2)]
        retrains.add_pending(store, pairs)
        for k, (a, s) in enumerate(pairs):
            fit = {"a": 10.0, "b": 20.0, "c": -5.0, "d": 15.0}[a] + (0.5 if k % 2 else -0.5)
            retrains.record(store, a, s, train_result(fitness=fit))
    text = build_report(read_run(run_dir), out_dir=tmp_path / "r2", thumbnails=False).read_text()
    effects = text.split("<h2>Mutation effects</h2>")[1].split("<h2>")[0]
    assert "<h3>Against the retrained parent</h3>" in effects
    assert "<th>neutral: mean (95 %)</th>" in effects and "from 4 bodies retrained" in effects
    # against the retrained parents (a 10, b 20, c -5, d 15): the same as in the run here
    assert "<td>all</td><td class=num>5</td><td class=num>4</td><td class=num><b>1.900</b>" \
        in effects.split("<h3>")[1]
    assert "left band simulates the tournaments" in text


def _with_film(run: Path) -> Path:
    stills = [np.full((48, 64, 3), 40 * i, dtype=np.uint8) for i in range(4)]
    write_video(run / "agents" / "g" / "video.mp4", stills, fps=4)
    return run


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


PROBE = """<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
window.addEventListener('load', () => {
  const imgs = [...document.images].map(i => [i.getAttribute('src'), i.complete, i.naturalWidth]);
  const pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify({imgs, errors: window.__errors});
  document.body.appendChild(pre);
});
</script>"""


def chromium_flags(profile: Path) -> list[str]:
    """Headless Chromium that loads local files, with its own profile folder."""
    return [_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--no-first-run", f"--user-data-dir={profile}", "--allow-file-access-from-files",
            "--virtual-time-budget=5000"]


def probe_in_chromium(page: Path, profile: Path) -> dict:
    """What PROBE reports (script errors, images) for `page` loaded in headless Chromium; the
    probed copy sits next to the page so its relative paths still work."""
    probe_page = page.parent / "_probe.html"
    probe_page.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))
    try:
        dom = subprocess.run([*chromium_flags(profile), "--dump-dom", probe_page.as_uri()],
                             capture_output=True, text=True, timeout=120, check=True).stdout
    finally:
        probe_page.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert found, "the probe did not run: " + dom[-500:]
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.skipif(_chromium() is None, reason="chromium is not installed "
                    "(apt-get install -y chromium) - the browser check cannot run")
@needs_gl
def test_report_opens_in_headless_chromium(report, tmp_path):
    probe = probe_in_chromium(report, tmp_path / "profile")
    shot = report.parent / "screenshot.png"
    subprocess.run([*chromium_flags(tmp_path / "profile"), f"--screenshot={shot}",
                    "--window-size=1280,2400", report.as_uri()], capture_output=True,
                   timeout=120, check=True)
    assert probe["errors"] == []
    assert len(probe["imgs"]) >= 4 + 10  # four figures, at least one thumbnail per agent
    broken = [src for src, complete, width in probe["imgs"] if not complete or width == 0]
    assert broken == []
    assert shot.stat().st_size > 10_000


def test_the_lineage_figure_keys_exactly_the_markers_it_draws():
    from dataclasses import replace

    from darlei.analysis.plots import lineage_plot
    from tests.analysis_population import population

    def keys(records):
        ax = lineage_plot(records).axes[0]
        return ax.get_title(), [t.get_text() for t in ax.get_legend().get_texts()]

    records = population()
    title, labels = keys(records)
    assert title == "Lineages (colour: initial ancestor)"  # markers are the legend's
    assert "failed (drawn below the rest)" in labels and "done" in labels
    no_failed = [r for r in records if r.status != "failed"]
    assert "failed (drawn below the rest)" not in keys(no_failed)[1]
    running = [replace(r, status="running") if r.status == "failed" else r for r in records]
    assert "running" in keys(running)[1]
