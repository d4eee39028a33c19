"""The front door for "train one creature": a TrainJob in, a TrainResult out.

The CLI, the evolution's workers, the sweeps and the benchmarks all call `train(job, task)`: the
task is the one `darlei.tasks.build` makes of the job unless one is given (as Brax's
`train(environment, ...)`); `train_on_task` does the work on any task with the contract of
darlei/tasks/base.py (tests use a tiny fake one).
A job that carries its parent's checkpoint starts from that policy mapped onto its body
(darlei/rl/inherit.py) and trains for `train.inherited_steps`. With an output folder, a training
writes `model.xml`, `checkpoint.pt`, `curve.json`, `result.json` and TensorBoard logs in `tb/`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from darlei.config import RunConfig
from darlei.contracts.behaviour import descriptor_json
from darlei.contracts.job import TrainJob
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError
from darlei.io import write_json, write_text
from darlei.rl.callbacks import ProgressBar, TensorBoard
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.device import processor, resolve_device
from darlei.rl.fitness import check_measure, fitness_of, needs_eval
from darlei.rl.runner import Callback, InitialState, Runner
from darlei.seeding import derive_seed
from darlei.tasks.base import Task
from darlei.threads import torch_threads

ProgressFn = Callable[[int, int, float], None]
"""progress(env_steps done, env_steps in all, env steps per second), after every update."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; the checkpoint of the policy so far was saved to `checkpoint`."""

    def __init__(self, checkpoint: str | None, result: TrainResult) -> None:
        super().__init__(checkpoint)
        self.checkpoint = checkpoint
        self.result = result


class ReportProgress(Callback):
    """Calls a ProgressFn after every update (the worker forwards it to the engine)."""

    def __init__(self, fn: ProgressFn, total: int) -> None:
        self.fn, self.total = fn, total

    def on_update(self, runner: Runner, record: dict[str, float]) -> None:
        self.fn(runner.env_steps, self.total, runner.env_steps / max(record["wall_s"], 1e-9))


def make_result(runner: Runner, task: Task, checkpoint: str | None = None,
                interrupted: bool = False, evaluation: dict[str, float] | None = None,
                fitness_key: str = "mean_reward", fitness_options: object = None
                ) -> TrainResult:
    """The TrainResult of a runner that has trained on `task` (and, if given, the figures of
    its deterministic evaluation); `fitness` is the measure `fitness_key` names
    (darlei/rl/fitness.py)."""
    ret, length = runner.episodes.means()
    wall = max(runner.times["wall"], 1e-9)
    sim, learn = runner.times["sim"] / wall, runner.times["learn"] / wall
    ev = evaluation or {}
    measures = {"mean_reward": runner.fitness(), "mean_return": ret,
                "mean_episode_length": length, "forward_speed": runner.forward_speed(),
                "eval_return": ev.get("mean_return", math.nan),
                "eval_episode_length": ev.get("mean_episode_length", math.nan),
                "eval_speed": ev.get("forward_speed", math.nan),
                "env_steps": float(runner.env_steps),
                "unstable_resets": float(task.unstable_resets)}
    return TrainResult(
        fitness=fitness_of(fitness_key, measures, fitness_options), mean_return=ret,
        mean_episode_length=length, forward_speed=measures["forward_speed"],
        env_steps=runner.env_steps, wall_s=wall,
        env_steps_per_s=runner.env_steps / wall, sim_fraction=sim, learn_fraction=learn,
        other_fraction=max(0.0, 1.0 - sim - learn), unstable_resets=int(task.unstable_resets),
        curve=tuple(runner.curve), checkpoint=checkpoint, interrupted=interrupted,
        mean_reward=measures["mean_reward"], fitness_key=fitness_key,
        eval_return=measures["eval_return"], eval_episode_length=measures["eval_episode_length"],
        eval_speed=measures["eval_speed"],
        precision=runner.ppo.precision, processor=processor(runner.ppo.device),
        behaviour=descriptor_json(runner.behaviour.descriptor()))


def train_on_task(task: Task, config: RunConfig, seed: int, out_dir: Path | None, *,
                  xml: str = "", progress: bool = False, callbacks: Sequence[Callback] = (),
                  on_progress: ProgressFn | None = None,
                  eval_task: Callable[[int], Task] | None = None,
                  initial_state: InitialState | None = None, total_steps: int | None = None,
                  inherited_from: str | None = None, zero_shot_only: bool = False
                  ) -> TrainResult:
    """Train a policy on `task` for `config.train.total_steps` env steps (see module).

    The policy is fresh, or, with `initial_state`, a warm start (darlei/rl/inherit.py) whose
    parent `inherited_from` names in the result; `total_steps` replaces the config's budget.
    With `train.eval_episodes` = K > 0, `eval_task(K)` makes a task of K envs on which the
    trained policy's mean action runs one episode each from fresh resets. With
    `train.zero_shot_steps` > 0 the starting policy first acts that long without learning and
    its fitness is the result's `zero_shot_fitness`; `zero_shot_only` stops there (the result's
    fitness is that zero-shot fitness, no checkpoint is written). Raises TrainingInterrupted (a
    KeyboardInterrupt) after saving the checkpoint on Ctrl-C.
    """
    check_measure(config.train)  # before the compute it would waste
    steps = config.train.total_steps if total_steps is None else total_steps
    cbs = list(callbacks)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        cbs.append(TensorBoard(out_dir / "tb"))
    if progress:
        cbs.append(ProgressBar(steps))
    if on_progress is not None:
        cbs.append(ReportProgress(on_progress, steps))
    with torch_threads(config.train.torch_threads):
        runner = Runner(task, config.ppo, config.train, seed, tuple(cbs), initial_state)
        zero_shot = math.nan
        if config.train.zero_shot_steps > 0:
            zero_shot = runner.zero_shot(config.train.zero_shot_steps)
        if zero_shot_only:
            return _zero_shot_result(runner, task, zero_shot, inherited_from)
        interrupted = False
        try:
            runner.train(steps)
        except KeyboardInterrupt:
            interrupted = True
        checkpoint = None
        if out_dir is not None:
            checkpoint = str(save_checkpoint(out_dir / "checkpoint.pt", runner.net, config, xml,
                                             env_steps=runner.env_steps, seed=seed))
        evaluation = None
        k = config.train.eval_episodes
        if k > 0 and not interrupted:
            if eval_task is None:
                raise ConfigError("train.eval_episodes needs a task to evaluate on")
            evaluation = _evaluate(runner, eval_task(k), config)
        key, options = config.train.fitness, config.train.fitness_options
        if needs_eval(key) and evaluation is None:  # interrupted before evaluating
            key, options = "mean_reward", None
        result = make_result(runner, task, checkpoint, interrupted, evaluation, key, options)
        result = dataclasses.replace(result, inherited_from=inherited_from,
                                     zero_shot_fitness=zero_shot)
        if out_dir is not None:
            write_json(out_dir / "curve.json", list(result.curve))
            write_json(out_dir / "result.json", result.summary())
    if interrupted:
        raise TrainingInterrupted(checkpoint, result)
    return result


def _zero_shot_result(runner: Runner, task: Task, fitness: float,
                      inherited_from: str | None) -> TrainResult:
    """The result of a zero-shot measurement alone: its fitness, its env steps, no training."""
    result = make_result(runner, task)
    return dataclasses.replace(result, fitness=fitness, mean_reward=fitness,
                               zero_shot_fitness=fitness, env_steps=runner.zero_shot_steps,
                               inherited_from=inherited_from, curve=())


def _evaluate(runner: Runner, task: Task, config: RunConfig) -> dict[str, float]:
    """One deterministic episode per env of `task` (closed after)."""
    from darlei.rl.evaluate import evaluate

    try:
        return evaluate(runner.net, task, max_steps=config.task.episode_length)
    finally:
        task.close()


def _make_folder(out_dir: Path) -> None:
    """`out_dir` and its parents made; ConfigError when it or a folder on its way is a file."""
    for path in (out_dir, *out_dir.parents):
        if path.exists() and not path.is_dir():
            where = "is a file" if path == out_dir else f"lies under {path}, which is a file"
            raise ConfigError(f"the output folder {out_dir} {where}, not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)


def train(job: TrainJob, task: Task | None = None, *, progress: bool = False,
          callbacks: Sequence[Callback] = (), on_progress: ProgressFn | None = None) -> TrainResult:
    """Train the job's creature on `task` (default: the job's own, `darlei.tasks.build`; the
    task is closed after) and return its result (see `train_on_task`).

    `progress` shows a progress bar on stderr; `on_progress` is called after every update.
    """
    from darlei.tasks.build import build_task  # lazy: the task imports MuJoCo

    config = job.config
    dev = resolve_device(job.device or config.train.device)
    out_dir = Path(job.out_dir) if job.out_dir is not None else None
    if out_dir is not None:
        _make_folder(out_dir)
        write_text(out_dir / "model.xml", job.xml)
    if task is None:
        with torch_threads(config.train.torch_threads):
            task = build_task(job, device=dev)

    def eval_task(k: int) -> Task:
        return build_task(job, num_envs=k, seed=derive_seed(job.seed, "evaluation"), device=dev)

    try:
        initial_state = None
        if job.inherits:
            from darlei.rl.inherit import warm_start
            from darlei.worlds.registry import world_obs_size

            # the copied normaliser count is capped at one rollout, so the child's own first
            # batch weighs as much as the parent's history (its new inputs start at 0 and 1)
            initial_state = warm_start(job.parent_checkpoint, job.xml,
                                       config.task.full_foot_wrench,
                                       count_cap=config.ppo.horizon * config.task.num_envs,
                                       world_inputs=world_obs_size(config.task),
                                       network=config.ppo.network)
        result = train_on_task(
            task, config, job.seed, out_dir, xml=job.xml, progress=progress,
            callbacks=callbacks, on_progress=on_progress, eval_task=eval_task,
            initial_state=initial_state, total_steps=job.total_steps(),
            inherited_from=(job.parent_id or "parent") if job.inherits else None,
            zero_shot_only=job.zero_shot_only)
        if job.brain_version is not None:
            result = dataclasses.replace(result, brain_version=job.brain_version)
        return result
    finally:
        task.close()
