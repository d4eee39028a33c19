"""`darlei bench train`: our PPO against Stable-Baselines3 PPO on one creature and budget.

Both trainers run in this one process, one after the other, on the same MJCF, task settings,
seed, envs, horizon and env-step budget. Reported: env steps/s of each and their ratio (target
>= 2x), fitness and forward speed over the same final window, our time split (simulation,
network, other; target other < 10 %), a deterministic evaluation of our final policy, and the
parts of a training measured alone (`darlei.bench.parts`), a rollout of them after each eighth
of our training so that both see the machine at the same moments: our throughput as a fraction
of the limit they give (target >= 0.85).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import platform
import time
from pathlib import Path
from typing import Any

import torch

from darlei import config as cfg
from darlei.bench.parts import PartsMeter
from darlei.errors import ConfigError
from darlei.io import finite
from darlei.rl.evaluate import evaluate
from darlei.rl.runner import Callback, Runner
from darlei.threads import torch_threads

QUADRUPED = Path(__file__).resolve().parent.parent / "assets" / "quadruped.xml"


def bench_config(steps: int, envs: int, horizon: int, seed: int) -> cfg.RunConfig:
    """The demo preset sized for the benchmark; the fitness window is a quarter of the budget."""
    base = cfg.preset("demo")
    return dataclasses.replace(
        base, seed=seed,
        task=dataclasses.replace(base.task, num_envs=envs),
        ppo=dataclasses.replace(base.ppo, horizon=horizon),
        train=dataclasses.replace(base.train, total_steps=steps,
                                  fitness_window=min(base.train.fitness_window,
                                                     max(envs, steps // 4))))


class _Updates(Callback):
    """Forwards only the updates to a progress bar that lives across the training's chunks."""

    def __init__(self, bar: Callback) -> None:
        self.bar = bar

    def on_update(self, runner: Runner, record: dict[str, float]) -> None:
        self.bar.on_update(runner, record)


PARTS_ROLLOUTS = 8
"""Rollouts of the parts measured, one after each eighth of our end-to-end training."""


def chunk_targets(total_steps: int, batch: int, chunks: int) -> list[int]:
    """Env-step targets that cut a training of `total_steps` into about `chunks` runs of
    whole updates (`batch` env steps each); the last is where one run would stop."""
    updates = max(1, math.ceil(total_steps / batch))
    return sorted({math.ceil(updates * k / chunks) * batch for k in range(1, chunks + 1)})


def run_ours(xml: str, config: cfg.RunConfig, seed: int, progress: bool
             ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Train with our PPO; the TrainResult summary plus a deterministic evaluation, and the
    parts measured between chunks of the training (darlei/bench/parts.py).

    The training runs in chunks of whole updates (the same updates as one run: `Runner.train`
    continues where it stopped) and its wall time excludes the parts' rollouts in between.
    """
    from darlei.contracts.job import make_job
    from darlei.rl.callbacks import ProgressBar
    from darlei.rl.train import make_result
    from darlei.tasks.build import build_task

    job = make_job(config, seed, xml)
    with torch_threads(config.train.torch_threads):
        task = build_task(job)
        meter = None
        try:
            meter = PartsMeter(xml, config, seed)
            bar = ProgressBar(config.train.total_steps, "darlei PPO") if progress else None
            runner = Runner(task, config.ppo, config.train, seed, (_Updates(bar),) if bar else ())
            batch = config.task.num_envs * config.ppo.horizon
            with bar.progress if bar else contextlib.nullcontext():  # one bar over the chunks
                for target in chunk_targets(config.train.total_steps, batch, PARTS_ROLLOUTS):
                    runner.train(target)
                    meter.measure()
            result = make_result(runner, task)
        finally:
            task.close()
            if meter is not None:
                meter.close()
        ev_task = build_task(job, num_envs=64, seed=seed + 1)
        try:
            ev = evaluate(runner.net, ev_task, max_steps=config.task.episode_length)
        finally:
            ev_task.close()
    out = result.summary()
    out["deterministic_eval"] = ev
    out["overhead_fraction"] = result.other_fraction
    return out, meter.result()


def run_bench(steps: int, envs: int, horizon: int, seed: int, model: Path | None = None,
              progress: bool = False, vec_env: str = "auto") -> dict[str, Any]:
    """Both trainers on the same creature and budget; a JSON-ready report."""
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3  # noqa: F401
    except ImportError as e:
        raise ConfigError(f"darlei bench train needs the bench extra ({e.name} is missing): "
                          "pip install 'darlei[bench]'") from None
    from darlei.bench.sb3_peer import probe_vec_env, train_sb3
    from darlei.morphology.model_file import load_model_file

    if vec_env not in ("auto", "dummy", "subproc"):
        raise ConfigError(f"--vec-env must be auto, dummy or subproc, got {vec_env!r}")
    config = bench_config(steps, envs, horizon, seed)
    path = model or QUADRUPED
    name, xml = load_model_file(path, config.morphology)
    t0 = time.perf_counter()
    ours, parts = run_ours(xml, config, seed, progress)
    rates = {}
    if vec_env == "auto":
        rates = probe_vec_env(xml, config, seed)
        vec_env = max(rates, key=rates.get)
    if progress:
        print(f"Stable-Baselines3 PPO ({vec_env} vec env), {steps} env steps ...", flush=True)
    peer = dataclasses.asdict(train_sb3(xml, config, seed, vec_env))

    return finite({
        "benchmark": "train", "creature": name, "model_file": str(path),
        "env_steps": steps, "num_envs": envs, "horizon": horizon, "seed": seed,
        "ours": ours, "sb3": peer, "sb3_vec_env_probe_steps_per_s": rates, "parts": parts,
        "fraction_of_limit": ours["env_steps_per_s"] / parts["limit_steps_per_s"],
        "steps_per_s_ratio": ours["env_steps_per_s"] / peer["env_steps_per_s"],
        "fitness_delta": ours["fitness"] - peer["fitness"],
        "speed_delta": ours["forward_speed"] - peer["forward_speed"],
        "targets": {"steps_per_s_ratio_min": 2.0, "overhead_fraction_max": 0.10,
                    "fraction_of_limit_min": 0.85},
        "meets_limit_target": ours["env_steps_per_s"] >= 0.85 * parts["limit_steps_per_s"],
        "meets_throughput_target": ours["env_steps_per_s"] >= 2.0 * peer["env_steps_per_s"],
        "meets_overhead_target": ours["other_fraction"] < 0.10,
        "meets_fitness_target": ours["fitness"] >= peer["fitness"],
        "wall_s": time.perf_counter() - t0,
        "versions": {"torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
                     "python": platform.python_version(),
                     "torch_threads": torch.get_num_threads()},
    })


def _num(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def print_report(report: dict[str, Any]) -> None:
    """A short human-readable table of the report."""
    from rich.table import Table

    from darlei import terminal

    o, p = report["ours"], report["sb3"]
    table = Table(title=f"PPO on {report['creature']}: {report['env_steps']} env steps, "
                  f"{report['num_envs']} envs x {report['horizon']}")
    for col in ("trainer", "env steps/s", "fitness", "speed m/s", "return", "sim share"):
        table.add_column(col)
    table.add_row("darlei", f"{o['env_steps_per_s']:,.0f}", f"{o['fitness']:.3f}",
                  f"{o['forward_speed']:.3f}", _num(o['mean_return'], 1),
                  f"{o['sim_fraction']:.0%}")
    table.add_row(f"SB3 ({p['vec_env']})", f"{p['env_steps_per_s']:,.0f}", f"{p['fitness']:.3f}",
                  f"{p['forward_speed']:.3f}", _num(p['mean_return'], 1), f"{p['sim_fraction']:.0%}")
    console = terminal.console()
    console.print(table)
    parts = report["parts"]
    console.print(f"the parts alone (µs per env step): simulation "
                  f"{parts['sim_s_per_step'] * 1e6:.1f}, inference "
                  f"{parts['inference_s_per_step'] * 1e6:.1f}, PPO update "
                  f"{parts['update_s_per_step'] * 1e6:.1f}: limit "
                  f"{parts['limit_steps_per_s']:,.0f} env steps/s; ours "
                  f"{report['fraction_of_limit']:.0%} of it (target >= 85 %)")
    console.print(f"throughput ratio {report['steps_per_s_ratio']:.2f}x (target >= 2); our "
                  f"overhead {o['other_fraction']:.1%} (target < 10 %); learn "
                  f"{o['learn_fraction']:.0%}")
