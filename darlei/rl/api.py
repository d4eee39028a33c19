"""Train one creature: the entry point the CLI and the evolution engine call.

`train_creature` builds the LocomotionTask for an MJCF text and trains it; `train_on_task` does
the work on any task with the same API (tests use a tiny fake one). Both write, when given an
output directory, `checkpoint.pt`, `curve.json`, `result.json` and TensorBoard logs in `tb/`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import torch

from darlei.config import MorphologyConfig, RunConfig
from darlei.errors import ConfigError, ModelError
from darlei.rl.callbacks import ProgressBar, TensorBoard
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.result import TrainResult, write_json
from darlei.rl.runner import Callback, Runner, Task


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; the checkpoint of the policy so far was saved to `checkpoint`."""

    def __init__(self, checkpoint: str | None, result: TrainResult) -> None:
        super().__init__(checkpoint)
        self.checkpoint = checkpoint
        self.result = result


def load_model_file(path: Path, morphology: MorphologyConfig) -> tuple[str, str]:
    """(name, MJCF text) of a genome JSON or an MJCF file; ModelError otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file {path} does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(f"cannot read model file {path}: {e}") from None
    stripped = text.lstrip()
    if path.suffix.lower() == ".json" or stripped.startswith("{"):
        from darlei.morphology.genome import Genome  # lazy: only genome users need morphology
        from darlei.morphology.mjcf import to_xml

        genome = Genome.from_json(text)
        return genome.id, to_xml(genome, morphology)
    if "<mujoco" in stripped[:2000]:
        return path.stem, text
    raise ModelError(f"model file {path} is neither a genome JSON nor an MJCF (<mujoco>) file")


def resolve_device(device: str | None) -> torch.device:
    """'auto' (or None) is CUDA when available, else the CPU; other names are checked."""
    name = device or "auto"
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"unknown torch device {name!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} requested but CUDA is not available here")
    return dev


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Use `n` torch intra-op threads (0: one per core) inside the block, then restore.

    torch's thread count is per process, so this touches no other process; set
    OMP_WAIT_POLICY=PASSIVE in the environment before Python starts to keep idle OpenMP
    threads from spinning against the simulator's (see docs/training.md).
    """
    before = torch.get_num_threads()
    torch.set_num_threads(n if n > 0 else max(1, os.cpu_count() or 1))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _result(runner: Runner, task: Task, checkpoint: str | None, interrupted: bool) -> TrainResult:
    ret, length = runner.episodes.means()
    wall = max(runner.times["wall"], 1e-9)
    sim, learn = runner.times["sim"] / wall, runner.times["learn"] / wall
    return TrainResult(
        fitness=runner.fitness(), mean_return=ret, mean_episode_length=length,
        forward_speed=runner.forward_speed(), env_steps=runner.env_steps, wall_s=wall,
        env_steps_per_s=runner.env_steps / wall, sim_fraction=sim, learn_fraction=learn,
        other_fraction=max(0.0, 1.0 - sim - learn),
        unstable_resets=int(getattr(task, "unstable_resets", runner.unstable)),
        curve=tuple(runner.curve), checkpoint=checkpoint, interrupted=interrupted)


def train_on_task(task: Task, config: RunConfig, seed: int, out_dir: Path | None, *,
                  xml: str = "", progress: bool = False, callbacks: Sequence[Callback] = (),
                  total_steps: int | None = None) -> TrainResult:
    """Train a fresh policy on `task` for `config.train.total_steps` env steps (see module)."""
    steps = config.train.total_steps if total_steps is None else total_steps
    if steps <= 0:
        raise ConfigError(f"train.total_steps must be positive, got {steps}")
    cbs = list(callbacks)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        cbs.append(TensorBoard(out_dir / "tb"))
    if progress:
        cbs.append(ProgressBar(steps))
    with torch_threads(config.train.torch_threads):
        runner = Runner(task, config.ppo, config.train, seed, tuple(cbs))
        interrupted = False
        try:
            runner.train(steps)
        except KeyboardInterrupt:
            interrupted = True
        checkpoint = None
        if out_dir is not None:
            checkpoint = str(save_checkpoint(out_dir / "checkpoint.pt", runner.net, config, xml,
                                             env_steps=runner.env_steps, seed=seed))
        result = _result(runner, task, checkpoint, interrupted)
        if out_dir is not None:
            write_json(out_dir / "curve.json", list(result.curve))
            write_json(out_dir / "result.json", result.summary())
    if interrupted:
        raise TrainingInterrupted(checkpoint, result)
    return result


def train_creature(xml: str, config: RunConfig, seed: int, out_dir: Path | None, *,
                   device: str | None = None, progress: bool = False,
                   callbacks: Sequence[Callback] = ()) -> TrainResult:
    """Build LocomotionTask(xml, config.task, seed) and train it (see `train_on_task`).

    `device` overrides config.train.device. Raises TrainingInterrupted (a KeyboardInterrupt)
    after saving the checkpoint when the user presses Ctrl-C.
    """
    dev = resolve_device(device or config.train.device)
    from darlei.tasks.locomotion import LocomotionTask  # lazy: the task imports MuJoCo

    with torch_threads(config.train.torch_threads):
        task = LocomotionTask(xml, config.task, seed, device=dev)
    try:
        return train_on_task(task, config, seed, out_dir, xml=xml, progress=progress,
                             callbacks=callbacks)
    finally:
        task.close()
