"""GPU device check of the MuJoCo Warp backend: throughput, compile cost, one paper-size training.

Run on a machine with a CUDA GPU (about 5-8 minutes); it prints a table and writes JSON:

    python benchmarks/gpu_check.py [--out benchmarks/results/gpu_check.json]
                                   [--worlds 2048,4096,8192,16384] [--seconds 2]
                                   [--train-steps N] [--skip-train] [--skip-cold]

1. first-step compile time of a new creature: cold (empty kernel cache, fresh process), warm (a
   different creature, fresh process, the cache from the cold run), and in-process (a third
   creature in that process after the second: what each later agent of a worker pays); every
   creature is new to the cache it meets (with --skip-cold the user's cache is used instead);
2. sim env steps/s (physics alone, and the whole LocomotionTask step) for each world count, for
   a UNIMAL and the quadruped;
3. one UNIMAL trained with the `paper` preset (PPO settings and 201 x 8192 x 16 env steps) on
   backend "warp", to compare with DARLEI's 3.41 minutes per agent per worker (RTX A6000).

Without CUDA it stops with an error; `--cpu-dry-run` runs a tiny version of every part on Warp's
CPU device instead (a check that the script works, not a measurement).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from darlei import seeding
from darlei.config import MorphologyConfig, TaskConfig, preset
from darlei.tasks.body import quadruped_xml

DARLEI_MINUTES_PER_AGENT = 3.41
"""DARLEI's reported training time per agent per worker on an RTX A6000 (the paper)."""


def unimal_xml(index: int) -> str:
    """The index-th benchmark UNIMAL (a fixed seed per index)."""
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import sample_genome

    cfg = MorphologyConfig()
    return to_xml(sample_genome(cfg, seeding.rng(index, "gpu-check"), f"bench{index}"), cfg)


def first_step(xml: str, device: str, num_envs: int) -> dict[str, float]:
    """Build a warp task for a new creature and time its construction and first step."""
    from darlei.tasks.locomotion import LocomotionTask

    def sync() -> None:
        if torch.device(device).type == "cuda":
            torch.cuda.synchronize(device)

    t0 = time.perf_counter()
    task = LocomotionTask(xml, TaskConfig(num_envs=num_envs, backend="warp"), seed=0, device=device)
    t1 = time.perf_counter()
    task.reset()  # the first forward pass: most kernels compile or load here
    sync()
    t2 = time.perf_counter()
    task.step(torch.zeros(num_envs, task.act_dim, device=task.device))
    sync()
    t3 = time.perf_counter()
    out = {"build_s": t1 - t0, "reset_s": t2 - t1, "first_step_s": t3 - t2, "total_s": t3 - t0}
    task.close()
    return out


def probe_in_subprocess(indices: list[int], device: str, cache: Path) -> list[dict[str, float]]:
    """first_step() of each UNIMAL in `indices`, in order, in one fresh Python process that
    uses kernel cache `cache`; the process's own wall time goes with the first."""
    env = dict(os.environ, DARLEI_WARP_CACHE=str(cache))
    cmd = [sys.executable, __file__, "--_probe", ",".join(map(str, indices)), "--_device", device]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"compile probe failed:\n{done.stderr[-3000:]}")
    results = json.loads(done.stdout.strip().splitlines()[-1])
    results[0]["process_s"] = time.perf_counter() - t0
    return results


def throughput(xml: str, worlds: int, device: str, seconds: float) -> dict[str, float]:
    """Env steps/s of the physics alone (random controls) and of the whole task step."""
    from darlei.tasks.locomotion import LocomotionTask

    cfg = TaskConfig(num_envs=worlds, backend="warp")
    task = LocomotionTask(xml, cfg, seed=0, device=device)
    task.reset()
    dev = task.device
    gen = torch.Generator(device=dev).manual_seed(0)

    def sync() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    def timed(fn) -> float:
        fn()  # compile / capture outside the timing
        sync()
        calls, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(10):
                fn()
            calls += 10
            sync()
        return worlds * calls / (time.perf_counter() - t0)

    phys = task.physics
    q0, v0 = phys.qpos.clone(), phys.qvel.clone()

    def physics_step() -> None:
        phys.ctrl.uniform_(-1.0, 1.0, generator=gen)
        bad = phys.step(cfg.substeps)
        if bad.any():  # unstable worlds restart from the start state, as in the task
            ids = bad.nonzero().squeeze(-1)
            phys.set_state(ids, q0[ids], v0[ids])

    def task_step() -> None:
        task.step(torch.rand(worlds, task.act_dim, device=dev, generator=gen) * 2 - 1)

    out = {"physics_steps_per_s": timed(physics_step), "task_steps_per_s": timed(task_step),
           "nconmax": phys.nconmax, "njmax": phys.njmax, "enlargements": phys.enlargements}
    task.close()
    return out


def train_paper(xml: str, device: str, steps: int | None, dry_run: bool) -> dict:
    from darlei.contracts.job import make_job
    from darlei.rl.train import train

    cfg = preset("smoke" if dry_run else "paper")
    cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, backend="warp"))
    if steps is not None:
        cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, total_steps=steps))
    with tempfile.TemporaryDirectory() as out:
        result = train(make_job(cfg, 0, xml, device=device, out_dir=out),
                       progress=True)
    summary = result.summary()
    summary["minutes"] = result.wall_s / 60.0
    summary["darlei_minutes"] = DARLEI_MINUTES_PER_AGENT
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/gpu_check.json"))
    ap.add_argument("--worlds", default="2048,4096,8192,16384")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--train-steps", type=int, default=None, help="override the paper's steps")
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--skip-cold", action="store_true", help="skip the empty-cache compile run")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--cpu-dry-run", action="store_true", help="tiny run on Warp's CPU device")
    ap.add_argument("--_probe", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_device", default="cuda:0", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args._probe is not None:  # child process of probe_in_subprocess
        indices = [int(i) for i in args._probe.split(",")]
        print(json.dumps([first_step(unimal_xml(i), args._device, 64) for i in indices]))
        return 0

    import warp as wp

    from darlei.sim.mujoco_warp import init_warp, kernel_cache_dir

    init_warp()
    if args.cpu_dry_run:
        device, worlds, seconds = "cpu", [64, 128], min(args.seconds, 1.0)
        train_steps = args.train_steps or 2048
    else:
        if not (torch.cuda.is_available() and wp.is_cuda_available()):
            raise SystemExit("gpu_check: no CUDA GPU visible to torch and Warp; this check "
                             "measures the GPU backend (use --cpu-dry-run to test the script)")
        device, worlds, seconds = "cuda:0", [int(w) for w in args.worlds.split(",")], args.seconds
        train_steps = args.train_steps
    report: dict = {"device": torch.cuda.get_device_name(0) if device != "cpu" else "Warp CPU",
                    "warp": wp.__version__, "cache": str(kernel_cache_dir()), "compile": {}}
    t_all = time.perf_counter()

    # 1. compile cost of new creatures: each creature is new to the cache it runs with
    with tempfile.TemporaryDirectory() as tmp:
        cache = kernel_cache_dir() if args.skip_cold else Path(tmp)
        if not args.skip_cold:
            report["compile"]["cold"] = probe_in_subprocess([1], device, cache)[0]
        warm = probe_in_subprocess([2, 3], device, cache)
        report["compile"]["warm_new_process"], report["compile"]["warm_in_process"] = warm
    print("compile:", json.dumps(report["compile"]), file=sys.stderr)

    # 2. throughput
    report["throughput"] = []
    creatures = () if args.skip_throughput else (("unimal", unimal_xml(5)),
                                                 ("quadruped", quadruped_xml()))
    for name, xml in creatures:
        for n in worlds:
            row = {"creature": name, "worlds": n, **throughput(xml, n, device, seconds)}
            print("throughput:", json.dumps(row), file=sys.stderr)
            report["throughput"].append(row)

    # 3. one paper-size training
    if not args.skip_train:
        report["train"] = train_paper(unimal_xml(5), device, train_steps, args.cpu_dry_run)
    report["total_s"] = time.perf_counter() - t_all

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print_table(report)
    return 0


def print_table(report: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    t = Table(title=f"MuJoCo Warp on {report['device']}")
    for col in ("creature", "worlds", "physics env steps/s", "task env steps/s", "nconmax/njmax"):
        t.add_column(col, justify="right")
    for r in report["throughput"]:
        t.add_row(r["creature"], str(r["worlds"]), f"{r['physics_steps_per_s']:,.0f}",
                  f"{r['task_steps_per_s']:,.0f}", f"{r['nconmax']}/{r['njmax']}")
    console.print(t)
    c = Table(title="first step of a new creature (s)")
    for col in ("case", "task build", "reset", "first step", "total", "process"):
        c.add_column(col, justify="right")
    for case, r in report["compile"].items():
        process = f"{r['process_s']:.1f}" if "process_s" in r else "-"
        c.add_row(case, *(f"{r[k]:.2f}" for k in ("build_s", "reset_s", "first_step_s",
                                                    "total_s")), process)
    console.print(c)
    if "train" in report:
        tr = report["train"]
        console.print(f"training: {tr['env_steps']:,} env steps in {tr['minutes']:.2f} min "
                      f"({tr['env_steps_per_s']:,.0f} steps/s, sim {tr['sim_fraction']:.0%}, "
                      f"fitness {tr['fitness']:.2f}); DARLEI: {tr['darlei_minutes']} min per "
                      "agent per worker on an RTX A6000")
    console.print(f"total {report['total_s']:.0f} s")


if __name__ == "__main__":
    raise SystemExit(main())
