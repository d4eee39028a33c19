"""`darlei bench train --networks mlp,limbs`: policy networks side by side on one body.

Each network trains the same creature with the same config (a preset's task, PPO and budget),
seed and threads, in this one process; the networks take turns for `repeats` rounds (mlp,
limbs, mlp, limbs, ...) so that a machine whose speed drifts slows both alike. Reported per
network: env steps/s (median over the rounds), its split (simulation, network, other), the
fitness reached, the parameter count and the network's work per env step (multiply-adds of one
forward pass per sample, measured by torch's FLOP counter, times 1 + 3 x mini_epochs: one
forward to act, then forward and backward, about three forwards, per mini-epoch); and each
network's throughput as a fraction of the first's.
"""

from __future__ import annotations

import platform
import statistics
import time
from pathlib import Path
from typing import Any

import torch

from darlei import config as cfg
from darlei.errors import ConfigError
from darlei.io import finite

QUADRUPED = Path(__file__).resolve().parent.parent / "assets" / "quadruped.xml"


def forward_macs(net: torch.nn.Module, obs: torch.Tensor) -> float:
    """Multiply-adds of one forward pass per sample of `net` on the observations `obs`."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        net(net.norm_obs(obs))
    return counter.get_total_flops() / 2 / obs.shape[0]


def train_once(xml: str, config: cfg.RunConfig, seed: int) -> dict[str, Any]:
    """One training of `config` on `xml`: its throughput, split and fitness, and its network's
    size and work."""
    from darlei.contracts.job import make_job
    from darlei.rl.runner import Runner
    from darlei.rl.train import make_result
    from darlei.tasks.build import build_task
    from darlei.threads import torch_threads

    job = make_job(config, seed, xml)
    with torch_threads(config.train.torch_threads):
        task = build_task(job)
        try:
            runner = Runner(task, config.ppo, config.train, seed)
            obs = task.reset()
            macs = forward_macs(runner.net, obs)
            runner.train(config.train.total_steps)
            result = make_result(runner, task)
        finally:
            task.close()
    return {"env_steps_per_s": result.env_steps_per_s, "fitness": result.fitness,
            "sim_fraction": result.sim_fraction, "learn_fraction": result.learn_fraction,
            "other_fraction": result.other_fraction, "wall_s": result.wall_s,
            "parameters": sum(p.numel() for p in runner.net.parameters()),
            "forward_macs_per_sample": macs,
            "macs_per_env_step": macs * (1 + 3 * config.ppo.mini_epochs)}


def run_network_bench(networks: tuple[str, ...], preset: str = "population",
                      model: Path | None = None, steps: int | None = None, seed: int = 0,
                      threads: int = 1, repeats: int = 3, sets: tuple[str, ...] = (),
                      progress: bool = False) -> dict[str, Any]:
    """The networks side by side (see the module docstring); a JSON-ready report."""
    from darlei.morphology.model_file import load_model_file

    if len(networks) < 2 or len(set(networks)) != len(networks):
        raise ConfigError(f"--networks needs two or more different networks, got "
                          f"{','.join(networks)}")
    if repeats < 1:
        raise ConfigError(f"--repeats must be >= 1, got {repeats}")
    base = cfg.override(cfg.preset(preset), list(sets))
    if steps is not None:
        base = cfg.set_path(base, "train.total_steps", steps)
    base = cfg.set_path(cfg.set_path(base, "train.torch_threads", threads), "task.nthread",
                        threads)
    configs = {n: cfg.set_path(base, "ppo.network", n) for n in networks}
    path = model or QUADRUPED
    name, xml = load_model_file(path, base.morphology)
    rounds: dict[str, list[dict[str, Any]]] = {n: [] for n in networks}
    t0 = time.perf_counter()
    for k in range(repeats):
        for n in networks:
            if progress:
                print(f"round {k + 1}/{repeats}: {n} on {name}, "
                      f"{base.train.total_steps:,} env steps ...", flush=True)
            rounds[n].append(train_once(xml, configs[n], seed))
    rows = {}
    for n, got in rounds.items():
        rates = [g["env_steps_per_s"] for g in got]
        rows[n] = {**got[0], "env_steps_per_s": statistics.median(rates),
                   "env_steps_per_s_rounds": rates,
                   "fitness_rounds": [g["fitness"] for g in got],
                   "options": cfg.to_dict(configs[n])["ppo"].get(n)}
    first = networks[0]
    return finite({
        "benchmark": "train_networks", "creature": name, "model_file": str(path),
        "preset": preset, "sets": list(sets), "env_steps": base.train.total_steps,
        "num_envs": base.task.num_envs, "horizon": base.ppo.horizon,
        "minibatch_size": base.ppo.minibatch_size, "mini_epochs": base.ppo.mini_epochs,
        "threads": threads, "seed": seed, "repeats": repeats, "networks": rows,
        "ratio_to_first": {n: rows[n]["env_steps_per_s"] / rows[first]["env_steps_per_s"]
                           for n in networks},
        "target_ratio_min": 0.5, "wall_s": time.perf_counter() - t0,
        "versions": {"torch": torch.__version__, "python": platform.python_version()},
        "processor": _processor(),
    })


def _processor() -> str | None:
    from darlei.rl.device import processor

    return processor(torch.device("cpu"))


def print_network_report(report: dict[str, Any]) -> None:
    """The side-by-side table."""
    from rich.table import Table

    from darlei import terminal

    table = Table(title=f"networks on {report['creature']}: {report['env_steps']:,} env steps, "
                  f"{report['num_envs']} envs x {report['horizon']}, {report['threads']} thread(s)"
                  f", median of {report['repeats']}")
    for col in ("network", "env steps/s", "x first", "fitness", "sim share", "parameters",
                "MACs per env step"):
        table.add_column(col)
    for n, row in report["networks"].items():
        table.add_row(n, f"{row['env_steps_per_s']:,.0f}", f"{report['ratio_to_first'][n]:.2f}",
                      f"{row['fitness']:.3f}", f"{row['sim_fraction']:.0%}",
                      f"{row['parameters']:,}", f"{row['macs_per_env_step']:,.0f}")
    terminal.console().print(table)

