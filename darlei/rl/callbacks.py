"""Runner callbacks that report progress: a rich progress bar and TensorBoard scalars."""

from __future__ import annotations

import math
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from darlei import terminal
from darlei.formatting import number
from darlei.rl.runner import Callback, Runner


class ProgressBar(Callback):
    """A rich bar of env steps with steps/s, the current mean return and forward speed."""

    def __init__(self, total_steps: int, description: str = "train") -> None:
        self.total = total_steps
        self.progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[sps]:>7} steps/s  return {task.fields[ret]:>8}  "
                       "speed {task.fields[speed]:>6} m/s"),
            TimeElapsedColumn(), console=terminal.console(stderr=True), transient=False)
        self.task_id = self.progress.add_task(description, total=total_steps, sps="-", ret="-",
                                              speed="-")

    def on_start(self, runner: Runner) -> None:
        self.progress.start()

    def on_update(self, runner: Runner, record: dict[str, float]) -> None:
        sps = record["env_steps"] / max(record["wall_s"], 1e-9)
        ret = record["mean_return"]
        self.progress.update(
            self.task_id, completed=min(int(record["env_steps"]), self.total), sps=f"{sps:,.0f}",
            ret="-" if math.isnan(ret) else f"{ret:.1f}", speed=number(record["update_speed"], 2))

    def on_end(self, runner: Runner) -> None:
        self.progress.stop()


class TensorBoard(Callback):
    """Every curve record as a TensorBoard scalar under train/, indexed by env steps."""

    def __init__(self, log_dir: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter  # heavy import, only when logging

        self.writer = SummaryWriter(log_dir=str(log_dir))

    def on_update(self, runner: Runner, record: dict[str, float]) -> None:
        step = int(record["env_steps"])
        for key, value in record.items():
            if key not in ("update", "env_steps") and not math.isnan(value):
                self.writer.add_scalar(f"train/{key}", value, step)

    def on_end(self, runner: Runner) -> None:
        self.writer.flush()
        self.writer.close()
