"""The cost of a report's pictures, and of the whole report of a large run (docs/analysis.md).

    python benchmarks/bench_report.py [--agents 600] [--bodies 100] [--compare 20]
                                      [--out benchmarks/results/bench_report.json]

Side by side in one process, on the same creatures (320x240 thumbnails):

- fresh context: a new GL context and MjrContext for every picture, with MuJoCo's default look
  (4096 shadow map, reflections), as `darlei report` drew them before;
- one context, default look: the GL context reused, the look unchanged;
- one context, thumbnail look: what `darlei report` does now (`pictures.THUMBNAIL`).

Then the whole `darlei report` of a synthetic run of `--agents` agents (their bodies cycle
through `--bodies` random UNIMAL creatures, each agent with its model.xml as a real run writes
it, a random lineage and fitness): thumbnails, figures and page, timed apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from darlei import config as cfg
from darlei.contracts.result import TrainResult
from darlei.io import write_json
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.store.db import Store
from darlei.store.records import AgentRecord


def _ways() -> dict[str, tuple[bool, object]]:
    """name -> (fresh GL context per picture?, look)."""
    from darlei.render.pictures import STILL, THUMBNAIL

    one_change = {f: getattr(THUMBNAIL, f) for f in ("reflections", "shadow_size", "texture_size",
                                                     "samples", "finite_floor")}
    ways: dict[str, tuple[bool, object]] = {
        "fresh_context_default_look": (True, STILL),
        "one_context_default_look": (False, STILL),
    }
    for name, value in one_change.items():
        ways[f"one_context_default_look_but_{name}={value}"] = (
            False, dataclasses.replace(STILL, **{name: value}))
    ways["one_context_thumbnail_look"] = (False, THUMBNAIL)
    return ways


def per_picture(xmls: list[str], rounds: int = 3) -> dict[str, float]:
    """Milliseconds per thumbnail for each way (module docstring), medians of `rounds`."""
    from darlei.render import pictures
    from darlei.render.offscreen import Offscreen

    w, h = 320, 240
    ways = _ways()
    times: dict[str, list[float]] = {k: [] for k in ways}
    with Offscreen(w, h) as target:
        pictures.picture(xmls[0], w, h, pictures.THUMBNAIL, target)  # warm up: shaders, caches
        for _ in range(rounds):  # interleaved, so a busy neighbour slows every way alike
            for name, (fresh, look) in ways.items():
                t0 = time.perf_counter()
                for x in xmls:
                    pictures.picture(x, w, h, look, None if fresh else target)
                times[name].append(1000 * (time.perf_counter() - t0) / len(xmls))
    return {k: float(np.median(v)) for k, v in times.items()}


def thumbnail_parts(xmls: list[str]) -> dict[str, float]:
    """Milliseconds per thumbnail (thumbnail look, one context) in each step."""
    from darlei.render import pictures
    from darlei.render.offscreen import Offscreen

    w, h = 320, 240
    look = pictures.THUMBNAIL
    parts = dict.fromkeys(("compile", "mjr_context", "draw_and_read", "png"), 0.0)
    with Offscreen(w, h) as target, tempfile.TemporaryDirectory() as tmp:
        pictures.picture(xmls[0], w, h, look, target)
        for i, x in enumerate(xmls):
            t0 = time.perf_counter()
            model, data = pictures.compile_picture(x, w, h, look)
            cam = pictures.framing_camera(model, data)
            t1 = time.perf_counter()
            view = target.view(model, w, h, shadows=look.shadows, reflections=look.reflections)
            t2 = time.perf_counter()
            image = view.render(data, cam)
            t3 = time.perf_counter()
            view.close()
            pictures.write_image(Path(tmp) / f"{i}.png", image, png_level=1)
            t4 = time.perf_counter()
            for k, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                parts[k] += 1000 * dt / len(xmls)
    return parts


def synthetic_run(run_dir: Path, agents: int, bodies: int, seed: int = 0) -> Path:
    """A finished-looking run of `agents` agents in a real store, each with its model.xml."""
    config = cfg.preset("smoke")
    pool = initial_pool(config.morphology, bodies, seed=seed)
    rng = np.random.default_rng(seed)
    initial = min(bodies, agents)
    with Store.create(run_dir, config) as store:
        records = []
        for i in range(agents):
            parent = None if i < initial else f"a{int(rng.integers(0, i)):04d}"
            body = pool[i % bodies].with_id(f"a{i:04d}", parent_id=parent,
                                            mutation=None if parent is None else "grow_limb")
            records.append(AgentRecord(id=body.id, created=i, generation=max(0, i - initial) // 50
                                       + (i >= initial), parent_id=parent,
                                       mutation=body.mutation, genome_json=body.to_json(),
                                       status="pending"))
            model = store.layout.model_file(body.id)
            model.parent.mkdir(parents=True, exist_ok=True)
            model.write_text(to_xml(body, config.morphology))
        store.add(records)
        for r in records:
            store.mark_running(r.id, "cpu:0")
            fit = float(rng.normal(2.0, 0.5))
            store.mark_done(r.id, TrainResult(
                fitness=fit, mean_return=fit * 100, mean_episode_length=500.0,
                forward_speed=fit / 2, env_steps=1_000_000, wall_s=60.0,
                env_steps_per_s=16_000.0, sim_fraction=0.6, learn_fraction=0.4,
                other_fraction=0.0, unstable_resets=0))
    return run_dir


def whole_report(run_dir: Path) -> dict[str, float]:
    """Seconds of `darlei report` on `run_dir`, by stage."""
    from darlei.analysis.report import build_report, default_out
    from darlei.analysis.rundata import read_run
    from darlei.render.report_pictures import make_pictures

    t0 = time.perf_counter()
    run = read_run(run_dir)
    t1 = time.perf_counter()
    pictures = make_pictures(run, default_out(run))
    t2 = time.perf_counter()
    build_report(run, pictures=pictures)
    t3 = time.perf_counter()
    if pictures.unavailable or pictures.thumb_errors:
        raise SystemExit(f"pictures failed: {pictures.unavailable or pictures.thumb_errors}")
    return {"read_s": t1 - t0, "thumbnails_s": t2 - t1, "figures_and_page_s": t3 - t2,
            "total_s": t3 - t0, "thumbnail_ms": 1000 * (t2 - t1) / len(run.records)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=600)
    ap.add_argument("--bodies", type=int, default=100)
    ap.add_argument("--compare", type=int, default=20, help="creatures of the side-by-side test")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_report.json"))
    args = ap.parse_args()

    config = cfg.preset("smoke")
    xmls = [to_xml(g, config.morphology)
            for g in initial_pool(config.morphology, args.compare, seed=1)]
    from darlei.render import gl

    backend = gl.backend()
    side = per_picture(xmls)
    parts = thumbnail_parts(xmls)
    print(f"backend {backend}; ms per 320x240 thumbnail (median of 3 rounds, "
          f"{args.compare} creatures):")
    for k, v in side.items():
        print(f"  {k:60s} {v:7.1f}")
    print("  thumbnail look, by step: " + ", ".join(f"{k} {v:.1f}" for k, v in parts.items()))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = synthetic_run(Path(tmp) / "run", args.agents, args.bodies)
        setup_s = time.perf_counter() - t0
        report = whole_report(run)
    print(f"report of a {args.agents}-agent run: {report['total_s']:.1f} s "
          f"(thumbnails {report['thumbnails_s']:.1f} s = {report['thumbnail_ms']:.0f} ms each, "
          f"figures and page {report['figures_and_page_s']:.1f} s; the run took "
          f"{setup_s:.0f} s to make)")
    write_json(args.out.parent.mkdir(parents=True, exist_ok=True) or args.out, {
        "backend": backend, "per_thumbnail_ms": side, "thumbnail_parts_ms": parts,
        "report": report, "agents": args.agents,
        "bodies": args.bodies, "cpus": os.cpu_count(), "machine": platform.processor() or
        platform.machine(), "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    })
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
