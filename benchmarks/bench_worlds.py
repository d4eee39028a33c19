"""Env steps/s of the locomotion task on flat ground vs variable terrain and the manipulation
world, side by side; writes JSON.

Same creatures (the packaged quadruped and the first UNIMAL of darlei's initial pool for seed 0),
same env count and random actions in [-1, 1]; worlds: flat, variable with the default height
map (209 points), variable with DERL's (1410 points), variable with every env moved onto an
obstacle (the terrain's costly part), and manipulation (variable terrain, the default map, and
a box per env resting on the terrain 15-24 m ahead). Each (creature, world) task is built
once and timed in alternating rounds, so load from other jobs falls on all of them alike; wall
and process-CPU rates are both recorded. Usage:

    python benchmarks/bench_worlds.py [--envs 256] [--seconds 2.5] [--rounds 2]
                                      [--out benchmarks/results/bench_worlds.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import mujoco
import torch

from darlei.config import MorphologyConfig, TaskConfig
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask

WORLDS = {
    "flat": {},
    "variable": {"world": "variable"},
    "variable_derl_map": {"world": "variable", "height_map_resolution": 1.0},
    "variable_on_obstacles": {"world": "variable"},
    "manipulation": {"world": "manipulation"},
}
"""World rows; `variable_on_obstacles` moves every env onto an obstacle before each round."""


def onto_obstacles(task: LocomotionTask, gen: torch.Generator) -> None:
    """Put every env's torso over a random point of an obstacle (hill, steps, rubble) of its
    corridor, at its start height above the ground there: random actions alone rarely take a
    creature off the flat start box, where the terrain costs least."""
    world, q = task.world, task._qpos.clone()
    for e in range(task.num_envs):
        segs = [s for s in world.corridors[int(task.world.tiles[e])].segments
                if s.kind not in ("start", "flat")]
        s = segs[int(torch.randint(len(segs), (1,), generator=gen))]
        u = float(torch.rand(1, generator=gen))
        q[e, 0] = task.origins[e, 0] + s.start + u * (s.end - s.start) - task.cfg.terrain_start_flat
    q[:, 2] = world.spawn_lift(q[:, 0:2], task._reach) + task.body.init_height
    task.physics.set_state(torch.arange(task.num_envs), q, torch.zeros_like(task._qvel))


def creatures() -> dict[str, str]:
    genome = initial_pool(MorphologyConfig(), 1, 0)[0]
    return {"quadruped": quadruped_xml(), f"unimal_{genome.id}": to_xml(genome, MorphologyConfig())}


def time_steps(task: LocomotionTask, seconds: float, gen: torch.Generator) -> tuple[int, float, float]:
    """(env steps, wall s, process CPU s) of random-action steps for about `seconds`."""
    actions = [torch.rand(task.num_envs, task.act_dim, generator=gen) * 2 - 1 for _ in range(16)]
    steps, wall0, cpu0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - wall0 < seconds:
        task.step(actions[steps % 16])
        steps += 1
    return steps * task.num_envs, time.perf_counter() - wall0, time.process_time() - cpu0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=2.5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_worlds.json"))
    args = ap.parse_args(argv)
    gen = torch.Generator().manual_seed(0)
    tasks: dict[tuple[str, str], LocomotionTask] = {}
    totals: dict[tuple[str, str], list[float]] = {}
    info: dict[str, dict] = {}
    for cname, xml in creatures().items():
        for wname, kw in WORLDS.items():
            t0 = time.perf_counter()
            task = LocomotionTask(xml, TaskConfig(num_envs=args.envs, **kw), seed=0)
            build = time.perf_counter() - t0
            task.reset()
            for _ in range(30):  # away from the resting start pose
                task.step(torch.rand(args.envs, task.act_dim, generator=gen) * 2 - 1)
            tasks[cname, wname] = task
            totals[cname, wname] = [0.0, 0.0, 0.0]
            m = task.arena.model
            info[f"{cname}/{wname}"] = {
                "obs_dim": task.obs_dim, "build_s": round(build, 3),
                "hfield_samples": int(m.nhfielddata),
                "hfield_mbytes": round(4 * m.nhfielddata / 1e6, 1),
                "model_mbytes": round(m.nbuffer / 1e6, 1) if hasattr(m, "nbuffer") else None}
    for _ in range(args.rounds):
        for key, task in tasks.items():
            if key[1] == "variable_on_obstacles":
                onto_obstacles(task, gen)
                for _ in range(5):
                    task.step(torch.rand(args.envs, task.act_dim, generator=gen) * 2 - 1)
            for i, v in enumerate(time_steps(task, args.seconds, gen)):
                totals[key][i] += v
    rows = []
    for (cname, wname), (steps, wall, cpu) in totals.items():
        flat_steps, flat_wall, flat_cpu = totals[cname, "flat"]
        rows.append({
            "creature": cname, "world": wname, **info[f"{cname}/{wname}"],
            "env_steps_per_s": round(steps / wall), "cpu_env_steps_per_s": round(steps / cpu),
            "vs_flat": round((steps / wall) / (flat_steps / flat_wall), 3),
            "vs_flat_cpu": round((steps / cpu) / (flat_steps / flat_cpu), 3)})
        print(f"{cname:>18} {wname:>18} obs {rows[-1]['obs_dim']:>5}  "
              f"{rows[-1]['env_steps_per_s']:>7} env/s  x{rows[-1]['vs_flat']:.2f} of flat  "
              f"(CPU time: {rows[-1]['cpu_env_steps_per_s']:>7}, x{rows[-1]['vs_flat_cpu']:.2f})")
    for task in tasks.values():
        task.close()
    result = {"envs": args.envs, "seconds_per_round": args.seconds, "rounds": args.rounds,
              "mujoco": mujoco.__version__, "torch": torch.__version__,
              "machine": platform.processor() or platform.machine(), "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
