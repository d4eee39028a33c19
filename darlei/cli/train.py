"""`darlei train`, `darlei play` and `darlei bench train`: PPO on one creature."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.common import (
    BackendOption,
    ConfigOption,
    Interrupted,
    PresetOption,
    SetOption,
    build_config,
    check_sizes,
)
from darlei.cli.paths import Output, check_outputs
from darlei.formatting import number

DeviceOption = typer.Option(None, "--device", help="Torch device: auto, cpu, cuda or cuda:N "
                            "(default: train.device of the config).")


def _notes_in_one_line(show):
    """warnings.showwarning that prints darlei's RetimedWarning as `darlei: note: ...` on
    stderr (one line, no source location) and leaves the others to `show`."""
    from darlei.tasks.body import RetimedWarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, RetimedWarning):
            typer.echo(f"darlei: note: {message}", err=True)
        else:
            show(message, category, filename, lineno, file, line)
    return showwarning


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("train")
    def train(
        model: Annotated[Path, typer.Argument(help="Genome JSON or MJCF file of the creature.")],
        steps: Annotated[int | None, typer.Option(
            "--steps", help="Env steps of training (train.total_steps).")] = None,
        num_envs: Annotated[int | None, typer.Option(
            "--num-envs", help="Parallel envs (task.num_envs).")] = None,
        seed: Annotated[int | None, typer.Option("--seed", help="Run seed (seed).")] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", help="Output directory (default: ./train-<model name>).")] = None,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
        json_: bool = typer.Option(False, "--json", metavar="",
                                   help="Print the result as JSON on stdout."),
        device: str | None = DeviceOption,
        backend: str | None = BackendOption,
        init: Annotated[Path | None, typer.Option(
            "--init", help="Start from the policy of this checkpoint.pt (a warm start: weights "
            "and normalizers mapped onto this creature by limb and joint names; not the "
            "optimizer).")] = None,
    ) -> None:
        """Train one creature with PPO; writes checkpoint.pt, curve.json, result.json, tb/."""
        from darlei import api
        from darlei.rl.train import TrainingInterrupted

        run = build_config(preset, config, set_, train__total_steps=steps,
                           task__num_envs=num_envs, seed=seed, train__device=device,
                           task__backend=backend)
        check_sizes(run)
        name, _ = api.body(model, config=run)
        out_dir = out if out is not None else Path(f"train-{name}")
        check_outputs(Output(out_dir, "dir", "--out" if out is not None else "the output folder"))
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _notes_in_one_line(warnings.showwarning)
                result = api.train(model, run, out=out_dir, init=init,
                                   progress=not json_)  # --json: the JSON alone
        except TrainingInterrupted as e:
            raise Interrupted(f"training interrupted after {e.result.env_steps} env steps; "
                              f"checkpoint saved to {e.checkpoint}") from None
        if json_:
            typer.echo(json.dumps(result.summary()))
            return
        typer.echo(f"{name}: fitness {number(result.fitness)}  return {number(result.mean_return, 1)}"
                   f"  episode length {number(result.mean_episode_length, 1)}  "
                   f"speed {number(result.forward_speed)} m/s")
        typer.echo(f"{result.env_steps} env steps in {result.wall_s:.1f} s "
                   f"({result.env_steps_per_s:,.0f}/s; sim {result.sim_fraction:.0%}, learn "
                   f"{result.learn_fraction:.0%}, other {result.other_fraction:.0%}); "
                   f"checkpoint {result.checkpoint}")

    @app.command("play")
    def play(
        checkpoint: Annotated[Path, typer.Argument(help="checkpoint.pt written by `darlei train`.")],
        episodes: int = typer.Option(8, "--episodes", "-k", min=1, max=100_000,
                                     help="Episodes to run "
                                     "(in parallel envs)."),
        json_: bool = typer.Option(False, "--json", metavar="",
                                   help="Print the result as JSON on stdout."),
        device: str | None = DeviceOption,
    ) -> None:
        """Run a checkpoint's deterministic policy; print mean return, length and speed."""
        from darlei.errors import CheckpointError
        from darlei.rl.checkpoint import load_policy
        from darlei.rl.device import resolve_device
        from darlei.rl.evaluate import evaluate

        dev = resolve_device(device)
        net, run, raw = load_policy(checkpoint, device=dev)
        from darlei.contracts.job import make_job
        from darlei.tasks.build import build_task  # after the checks: imports MuJoCo

        job = make_job(run, int(raw["seed"]), raw["xml"])
        task_cfg = job.config.task
        task = build_task(job, num_envs=episodes, device=dev)
        try:
            if (task.obs_dim, task.act_dim) != (net.obs_dim, net.act_dim):
                raise CheckpointError(
                    f"checkpoint {checkpoint} does not fit the task rebuilt from its own MJCF "
                    f"(obs/act dims {net.obs_dim}/{net.act_dim} vs {task.obs_dim}/{task.act_dim})")
            stats = evaluate(net, task, max_steps=task_cfg.episode_length)
        finally:
            task.close()
        if json_:
            typer.echo(json.dumps(stats))
            return
        typer.echo(f"{int(stats['episodes'])} episodes: return {stats['mean_return']:.1f}  "
                   f"length {stats['mean_episode_length']:.1f}  "
                   f"speed {number(stats['forward_speed'])} m/s")

    @bench_app.command("train")
    def bench_train(
        json_: bool = typer.Option(False, "--json", metavar="",
                                   help="Print the report as JSON on stdout."),
        steps: int | None = typer.Option(None, "--steps", min=1, max=10**9,
                                         help="Env steps per trainer (default 300,000; with "
                                         "--networks the preset's)."),
        envs: int = typer.Option(256, "--envs", min=1, max=16_384,
                                 help="Parallel envs of both trainers."),
        horizon: int = typer.Option(32, "--horizon", min=1, max=4096,
                                    help="Rollout length of both trainers."),
        seed: int = typer.Option(0, "--seed", help="Seed of both trainers."),
        out: Annotated[Path | None, typer.Option(
            "--out", help="Also write the JSON report here.")] = None,
        model: Annotated[Path | None, typer.Option(
            "--model", help="Creature (default: the bundled quadruped).")] = None,
        vec_env: str = typer.Option("auto", "--vec-env", help="SB3 vector env: auto (probe "
                                    "both, take the faster), dummy or subproc."),
        networks: str | None = typer.Option(
            None, "--networks", help="Instead of SB3: these policy networks side by side "
            "(e.g. mlp,limbs) on the preset's task and batch (docs/brain.md)."),
        preset: str = typer.Option("population", "--preset", show_default=False,
                                   help="The preset (default: population) whose task, PPO and "
                                   "budget the networks of --networks train with."),
        set_: list[str] | None = SetOption,
        repeats: int = typer.Option(3, "--repeats", min=1, max=100, help="Rounds of "
                                    "--networks (they take turns; the median is reported)."),
        threads: int = typer.Option(1, "--threads", min=1, max=4096, help="Torch and "
                                    "simulation threads of --networks (1: as each of 2 "
                                    "evolution workers on 2 cores)."),
    ) -> None:
        """Our PPO against Stable-Baselines3 PPO on the same creature, task and budget; or,
        with --networks, policy networks side by side."""
        check_outputs(out and Output(out, "file", "--out"))

        def emit(report: dict, show: Callable[[dict], None]) -> None:
            if out is not None:
                out.write_text(json.dumps(report, indent=1))
            if json_:
                typer.echo(json.dumps(report))
            else:
                show(report)

        if networks is not None:
            from darlei.bench.networks import print_network_report, run_network_bench

            emit(run_network_bench(tuple(n.strip() for n in networks.split(",")),
                                   preset=preset, model=model, steps=steps, seed=seed,
                                   threads=threads, repeats=repeats, sets=tuple(set_ or ()),
                                   progress=not json_), print_network_report)
            return
        from darlei.bench.train import print_report, run_bench

        emit(run_bench(steps=steps or 300_000, envs=envs, horizon=horizon, seed=seed,
                       model=model, progress=not json_, vec_env=vec_env), print_report)
