"""`darlei bench sim`: the batched task against the physics ceiling and a gymnasium peer.

All three are measured in one run on the same creature with the same timestep and substeps,
driven by the same kind of random actions (uniform in [-1, 1], falls reset as in the task):

- task: `LocomotionTask` env steps/s, observations, rewards and resets included, and the
  share of its wall time inside the simulator call, which splits a shortfall into the batch's
  part (the simulator against the ceiling) and the task's own (its tensor work per step);
- ceiling: cores x 1 / (single-thread `mj_step` time) / substeps, what perfect scaling of bare
  MuJoCo would give, timed on snapshots of the task's own states right after the task run;
- all cores: the same bare MuJoCo work measured on one thread per core at once, right after;
  what the machine's cores really give side by side, which on a VM can be well below the
  extrapolation, and so what the task's own cost is judged against;
- peer: `CreatureEnv` in gymnasium's SyncVectorEnv and AsyncVectorEnv (one process per core),
  the faster of the two. The peer does not depend on N, so it is measured once.

With `repeats` > 1 every N is measured that many times, the N interleaved (all N, then all N
again), each time task then ceiling: a row is the run of median fraction of the ceiling, and
the fractions of all runs give the spread. Other jobs on the machine then move both sides of
a ratio alike instead of one N's figures.
"""

from __future__ import annotations

import os
import platform
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace

import mujoco
import numpy as np
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed, rng
from darlei.tasks.locomotion import LocomotionTask


@dataclass(frozen=True)
class SimBenchRow:
    """One env count's figures."""

    num_envs: int
    env_steps_per_s: float
    ceiling_env_steps_per_s: float
    frac_of_ceiling: float
    peer_env_steps_per_s: float
    speedup_vs_peer: float
    mj_step_us: float
    unstable_resets: int
    cpu_env_steps_per_s: float
    """Task env steps per process CPU-second x cores: less sensitive to other jobs' load."""
    cpu_ceiling_env_steps_per_s: float
    """Ceiling from the thread CPU time of mj_step (likewise)."""
    frac_of_ceiling_runs: tuple[float, ...] = ()
    """Every repeat's fraction of the ceiling, in order (the row is the median one's)."""
    cpu_frac_of_ceiling_runs: tuple[float, ...] = ()
    """Likewise on CPU time."""
    physics_share: float = 0.0
    """Share of the task's wall time spent in the simulator call (the rest is the task's own
    tensor work: observations, rewards, resets)."""
    physics_frac_of_ceiling: float = 0.0
    """The simulator call alone against the ceiling (env steps per second inside it):
    frac_of_ceiling = physics_frac_of_ceiling x physics_share, which tells whether a shortfall
    is the batch's or the task's."""
    parallel_ceiling_env_steps_per_s: float = 0.0
    """Bare MuJoCo measured on every core at once on the same work (`parallel_ceiling`)."""
    frac_of_parallel_ceiling: float = 0.0
    """The task against that: what the task costs beyond bare MuJoCo on the same cores."""
    frac_of_parallel_ceiling_runs: tuple[float, ...] = ()
    parallel_scaling: float = 0.0
    """Measured all-core rate over one core's: cores when cores scale perfectly."""


def cores() -> int:
    """CPU cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def machine() -> dict[str, object]:
    """What a benchmark's figures were measured on (its JSON's "machine"): CPU kind, cores, the
    load average then (other jobs), Python and torch."""
    from darlei.rl.device import cpu_name

    return {"cpu": cpu_name(), "cores": cores(), "load_average": list(os.getloadavg()),
            "python": platform.python_version(), "torch": torch.__version__}


@dataclass(frozen=True)
class TaskRate:
    """One timed run of the full task."""

    env_steps_per_s: float
    unstable_resets: int
    cpu_env_steps_per_s: float
    physics_share: float
    """Share of the wall time inside the simulator call (`physics.step`)."""


def task_rate(xml: str, cfg: TaskConfig, seconds: float, seed: int = 0, warmup: int = 30
              ) -> tuple[TaskRate, LocomotionTask]:
    """The full task's rates with random actions, timed after `warmup` control steps; the task
    is returned for `ceiling`."""
    task = LocomotionTask(xml, cfg, seed)
    gen = torch.Generator().manual_seed(derive_seed(seed, "bench", "actions"))
    pool = [torch.rand(cfg.num_envs, task.act_dim, generator=gen) * 2 - 1 for _ in range(8)]
    task.reset()
    for i in range(warmup):  # away from the resting start pose, which is cheaper to simulate
        task.step(pool[i % len(pool)])
    inner, inside = task.physics.step, [0.0]

    def timed(nstep: int) -> torch.Tensor:  # the simulator call, clocked where the task makes it
        t0 = time.perf_counter()
        try:
            return inner(nstep)
        finally:
            inside[0] += time.perf_counter() - t0

    task.physics.step = timed  # type: ignore[method-assign]
    try:
        steps, start, cpu0 = 0, time.perf_counter(), time.process_time()
        while steps < 3 or time.perf_counter() - start < seconds:
            task.step(pool[steps % len(pool)])
            steps += 1
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
    finally:
        del task.physics.step  # the instance attribute: the method shows through again
    n = steps * cfg.num_envs
    return TaskRate(n / wall, task.unstable_resets, n / cpu * cores(), inside[0] / wall), task


@dataclass(frozen=True)
class _Repeat:
    """One repeat of one N: the task's run and the ceilings timed right after it."""

    task: TaskRate
    ceiling: float
    mj_step_us: float
    cpu_ceiling: float
    all_cores: float


_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def ceiling_work(task: LocomotionTask, seed: int = 0, sample: int = 256
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(states (worlds, nstate), controls (8, nu)): snapshots of up to `sample` of the task's
    worlds (the states the task is visiting) and the random controls both ceilings step them
    with, so that they simulate the task's contacts."""
    model, batch = task.arena.model, task.physics.batch
    gen = rng(seed, "bench", "ceiling")
    worlds = gen.choice(task.arena.num_worlds, min(sample, task.arena.num_worlds), replace=False)
    data = mujoco.MjData(model)
    states = np.empty((len(worlds), mujoco.mj_stateSize(model, _STATE)))
    for row, w in zip(states, worlds, strict=True):
        batch.get_data(int(w), data)
        mujoco.mj_getState(model, data, row, _STATE)
    return states, gen.uniform(-1, 1, (8, model.nu))


def _bare(model: mujoco.MjModel, states: np.ndarray, controls: np.ndarray, substeps: int,
          seconds: float, start: threading.Barrier | None = None) -> tuple[int, float, float]:
    """(mj_steps, wall s, thread CPU s): each state in turn stepped under every control on one
    MjData, for at least `seconds` (after `start`, if given, lets every thread go)."""
    data = mujoco.MjData(model)
    if start is not None:
        start.wait()
    steps, t0, c0 = 0, time.perf_counter(), time.thread_time()
    while steps == 0 or time.perf_counter() - t0 < seconds:
        for state in states:
            mujoco.mj_setState(model, data, state, _STATE)
            for c in controls:
                data.ctrl[:] = c
                mujoco.mj_step(model, data, nstep=substeps)
            steps += len(controls) * substeps
            if time.perf_counter() - t0 >= seconds:
                break
    return steps, time.perf_counter() - t0, time.thread_time() - c0


def ceiling(task: LocomotionTask, work: tuple[np.ndarray, np.ndarray],
            seconds: float) -> tuple[float, float, float]:
    """(ceiling env steps/s on all cores, us per single-thread mj_step, CPU-time ceiling).

    Single-thread `mj_step` on one MjData over `work` (`ceiling_work`), times the cores: what
    perfect scaling of bare MuJoCo would give. A world of K agents counts K env steps per step.
    """
    substeps, k = task.cfg.substeps, task.arena.agents_per_world
    steps, wall, cpu = _bare(task.arena.model, *work, substeps, seconds)
    per_step, cpu_step = wall / steps, cpu / steps
    return (cores() * k / per_step / substeps, per_step * 1e6, cores() * k / cpu_step / substeps)


def parallel_ceiling(task: LocomotionTask, work: tuple[np.ndarray, np.ndarray],
                     seconds: float) -> float:
    """Env steps/s of bare MuJoCo measured on every core at once: one thread per core, each
    doing the single-thread ceiling's work on its own MjData, started together.

    The extrapolated ceiling assumes that a second busy core runs as fast as one alone; on a VM
    it need not (the host's cores, caches and other guests): on the 2-vCPU development VM this
    measured 1.5-2.2 times one core's rate from one run to the next (docs/population.md).
    `mj_step` releases the interpreter lock, and the Python between two calls (the controls, a
    state load) is a few percent of one.
    """
    substeps, k, n = task.cfg.substeps, task.arena.agents_per_world, cores()
    start = threading.Barrier(n)
    results: list[tuple[int, float, float]] = [(0, 1.0, 1.0)] * n

    def run(i: int) -> None:
        results[i] = _bare(task.arena.model, *work, substeps, seconds, start)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(1, n)]
    for t in threads:
        t.start()
    run(0)
    for t in threads:
        t.join()
    return sum(steps / wall for steps, wall, _ in results) * k / substeps


def peer_rate(xml: str, cfg: TaskConfig, seconds: float, num_envs: int,
              seed: int = 0) -> dict[str, float]:
    """Env steps/s of CreatureEnv in SyncVectorEnv (num_envs) and AsyncVectorEnv (one per core)."""
    import gymnasium as gym

    from darlei.bench.gym_env import CreatureEnv

    out: dict[str, float] = {}
    gen = rng(seed, "bench", "peer")

    def make() -> Callable[[], CreatureEnv]:
        return lambda: CreatureEnv(xml, cfg)

    for name, n, cls in (("sync", num_envs, gym.vector.SyncVectorEnv),
                         ("async", cores(), gym.vector.AsyncVectorEnv)):
        env = cls([make() for _ in range(n)])
        try:
            env.reset(seed=int(derive_seed(seed, "bench", name) % 2**31))
            actions = gen.uniform(-1, 1, (8, n, env.single_action_space.shape[0]))
            for a in actions[:2]:
                env.step(a)
            steps, start, cpu0 = 0, time.perf_counter(), time.process_time()
            while steps < 3 or time.perf_counter() - start < seconds:
                env.step(actions[steps % len(actions)])
                steps += 1
            out[name] = steps * n / (time.perf_counter() - start)
            if name == "sync":  # one process on one core: its CPU time is the whole cost
                out["sync_cpu"] = steps * n / (time.process_time() - cpu0)
        finally:
            env.close()
    return out


def bench_sim(xml: str, cfg: TaskConfig, env_counts: Sequence[int], *, seconds: float = 5.0,
              peer_envs: int = 16, seed: int = 0, repeats: int = 1,
              progress: Callable[[str], None] | None = None) -> dict:
    """Measure every N (ceiling right after each task run), `repeats` times interleaved, and
    the peer; a JSON-ready dict."""
    say = progress or (lambda _msg: None)
    say("gymnasium peer")
    peer = peer_rate(xml, cfg, seconds, peer_envs, seed)
    best_peer = max(peer["sync"], peer["async"])
    runs: dict[int, list[_Repeat]] = {}
    for r in range(repeats):
        for n in env_counts:
            say(f"task N={n}" + (f" (repeat {r + 1} of {repeats})" if repeats > 1 else ""))
            got, task = task_rate(xml, replace(cfg, num_envs=n), seconds, seed)
            say(f"ceilings (bare mj_step on the task's states, one core, then all) for N={n}")
            work = ceiling_work(task, seed)
            ceil, us, cpu_ceil = ceiling(task, work, seconds / 2)
            every = parallel_ceiling(task, work, seconds / 2)
            task.close()
            runs.setdefault(n, []).append(_Repeat(got, ceil, us, cpu_ceil, every))
    rows = []
    for n, got in runs.items():
        fracs = tuple(g.task.env_steps_per_s / g.ceiling for g in got)
        m = got[fracs.index(statistics.median_low(fracs))]
        rate = m.task.env_steps_per_s
        rows.append(SimBenchRow(
            n, rate, m.ceiling, rate / m.ceiling, best_peer, rate / best_peer, m.mj_step_us,
            m.task.unstable_resets, m.task.cpu_env_steps_per_s, m.cpu_ceiling, fracs,
            tuple(g.task.cpu_env_steps_per_s / g.cpu_ceiling for g in got),
            m.task.physics_share, rate / m.task.physics_share / m.ceiling, m.all_cores,
            rate / m.all_cores, tuple(g.task.env_steps_per_s / g.all_cores for g in got),
            m.all_cores / m.ceiling * cores()))
    return {
        "machine": {"cores": cores(), "mujoco": mujoco.__version__, "torch": torch.__version__,
                    "cpu": _cpu_name()},
        "substeps": cfg.substeps, "timestep": cfg.timestep, "seconds_per_measure": seconds,
        "repeats": repeats,
        "peer": {"sync_env_steps_per_s": peer["sync"], "sync_envs": peer_envs,
                 "sync_cpu_env_steps_per_s": peer["sync_cpu"],
                 "async_env_steps_per_s": peer["async"], "async_envs": cores()},
        "rows": [asdict(r) for r in rows],
    }


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def format_table(result: dict) -> list[tuple[str, ...]]:
    """Rows of strings for a printed table (header first)."""
    head = ("N", "task env/s", "ceiling env/s", "of ceiling", "batch alone", "task's own",
            "all cores env/s", "of all cores", "peer env/s", "vs peer")
    body = [(str(r["num_envs"]), f"{r['env_steps_per_s']:,.0f}",
             f"{r['ceiling_env_steps_per_s']:,.0f}", f"{r['frac_of_ceiling']:.0%}" + _spread(r),
             f"{r['physics_frac_of_ceiling']:.0%}", f"{1 - r['physics_share']:.0%}",
             f"{r['parallel_ceiling_env_steps_per_s']:,.0f}",
             f"{r['frac_of_parallel_ceiling']:.0%}" + _spread(r, "frac_of_parallel_ceiling_runs"),
             f"{r['peer_env_steps_per_s']:,.0f}", f"{r['speedup_vs_peer']:.1f}x")
            for r in result["rows"]]
    return [head, *body]


def _spread(row: dict, key: str = "frac_of_ceiling_runs") -> str:
    """' (lo-hi %)' over the repeats, or '' for one run."""
    fracs = row.get(key, ())
    return f" ({min(fracs):.0%}-{max(fracs):.0%})" if len(fracs) > 1 else ""

