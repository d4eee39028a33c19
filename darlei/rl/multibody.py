"""One policy trained on several bodies at once, and a policy's zero-shot fitness on a body.

`train_shared` puts every body's task into one shared batch (darlei/tasks/multi.py): each
update of the body-agnostic network (ppo.network=limbs) learns from all of them. Its
checkpoint is an ordinary one for the first body (the weights fit every body), so `darlei
play`, `darlei train OTHER --init` and `zero_shot` take it. `zero_shot` measures what a policy
does on a body it never trained on: it acts as in training (sampled actions), without learning,
for `steps` env steps, and the fitness is the training's measure over them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

from darlei.config import RunConfig
from darlei.contracts.job import make_job
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError
from darlei.io import write_json, write_text
from darlei.rl.checkpoint import checkpoint_bytes
from darlei.rl.network_catalog import body_agnostic
from darlei.threads import torch_threads


def _check(config: RunConfig) -> None:
    if not body_agnostic(config.ppo):
        raise ConfigError(f"several bodies share one policy only with a network whose weights "
                          f"fit every body (ppo.network=limbs), not {config.ppo.network!r}")


def train_shared(xmls: Sequence[str], config: RunConfig, seed: int,
                 out_dir: Path | None = None, progress: bool = False,
                 on_progress: Callable[[int, int, float], None] | None = None
                 ) -> tuple[TrainResult, bytes]:
    """Train one policy on every body of `xmls` at once (each with `task.num_envs` envs) for
    `train.total_steps` env steps of all of them together; (its result, its checkpoint bytes).
    With `out_dir`: model.xml (the first body), checkpoint.pt, curve.json and result.json."""
    from darlei.rl.runner import Runner
    from darlei.rl.train import make_result
    from darlei.tasks.build import build_task
    from darlei.tasks.multi import MultiBodyTask

    _check(config)
    if len(xmls) < 2:
        raise ConfigError("a shared training needs two or more bodies")
    callbacks = []
    if progress:
        from darlei.rl.callbacks import ProgressBar

        callbacks.append(ProgressBar(config.train.total_steps))
    if on_progress is not None:
        from darlei.rl.train import ReportProgress

        callbacks.append(ReportProgress(on_progress, config.train.total_steps))
    with torch_threads(config.train.torch_threads):
        tasks = []
        try:
            for i, xml in enumerate(xmls):
                tasks.append(build_task(make_job(config, seed, xml), seed=seed + i))
            multi = MultiBodyTask(tasks)
            runner = Runner(multi, config.ppo, config.train, seed, tuple(callbacks))
            runner.train(config.train.total_steps)
            result = make_result(runner, multi)
        finally:
            for t in tasks:
                t.close()
        first = tasks[0]
        data = checkpoint_bytes(runner.net.state_dict(), config, xmls[0], obs_dim=first.obs_dim,
                                act_dim=first.act_dim, env_steps=runner.env_steps, seed=seed,
                                extra={"bodies": len(xmls)})
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_text(out_dir / "model.xml", xmls[0])
        (out_dir / "checkpoint.pt").write_bytes(data)
        write_json(out_dir / "curve.json", list(result.curve))
        write_json(out_dir / "result.json", result.summary())
        result = dataclasses.replace(result, checkpoint=str(out_dir / "checkpoint.pt"))
    return result, data


def zero_shot(policy: bytes, xml: str, config: RunConfig, seed: int, steps: int) -> float:
    """The fitness of the policy in the checkpoint bytes `policy` on the body `xml`, acting
    without learning for at least `steps` env steps (see the module docstring)."""
    from darlei.rl.train import train

    _check(config)
    if steps < 1:
        raise ConfigError(f"zero-shot steps must be >= 1, got {steps}")
    run = dataclasses.replace(config, train=dataclasses.replace(config.train,
                                                                zero_shot_steps=steps))
    job = make_job(run, seed, xml, parent_checkpoint=policy, parent_id="policy",
                   zero_shot_only=True)
    return float(train(job).fitness)
