"""The typed job "train one creature": everything a training needs, and nothing else.

A job crosses process boundaries (the evolution's worker processes, Ray tasks), so it is plain
data: the creature as MJCF text (a genome is turned into MJCF before the job is made, by the
part that owns genomes), the training's config, the torch device and, when artifacts should be
written, the folder for them. A job has one seed, `config.seed`: `make_job` resolves the run's
terrain seed into the task section first, so the job needs the run's seed for nothing else. A
warm start carries its parent's checkpoint as bytes, not as a path: a Ray node shares no
filesystem with the engine.
"""

from __future__ import annotations

import base64
import dataclasses
from dataclasses import dataclass
from typing import Any

from darlei import config as cfg
from darlei.errors import ConfigError, not_utf8, utf8_refusal


@dataclass(frozen=True)
class TrainJob:
    """Train one creature with PPO (see `darlei.rl.train.train`)."""

    config: cfg.RunConfig
    """The training's config: the task, PPO and training sections; `seed` is this training's
    seed (initialisation, actions, minibatches, resets) and the task's terrain seed is explicit."""
    xml: str
    """The creature as MJCF text."""
    name: str = "model"
    """A name for messages (an agent's id)."""
    device: str | None = None
    """Torch device ('auto', 'cpu', 'cuda:N'); None: the config's train.device."""
    out_dir: str | None = None
    """Folder for checkpoint.pt, curve.json, result.json, model.xml and tb/; None: no files."""
    parent_checkpoint: bytes = b""
    """A warm start: the bytes of the parent's checkpoint.pt, whose policy is mapped onto this
    creature by limb and joint names (`darlei.rl.inherit`); empty: train from scratch."""
    parent_id: str = ""
    """Whose checkpoint `parent_checkpoint` is (recorded in the result as `inherited_from`)."""
    brain_version: int | None = None
    """The population brain's version `parent_checkpoint` holds (evolution.brain=shared),
    recorded in the result so the engine knows what the training started from."""
    zero_shot_only: bool = False
    """Measure the starting policy's zero-shot fitness (train.zero_shot_steps) and stop: no
    update (the brain's probes on held-out bodies)."""

    def __post_init__(self) -> None:
        if not self.xml:
            raise ConfigError("a training job needs the creature's MJCF text")
        if getattr(self.config.task.world_options, "terrain_seed", 0) < 0:
            raise ConfigError(f"a training job needs an explicit task.{self.config.task.world}"
                              ".terrain_seed (make_job resolves the run's)")
        if self.parent_id and not self.parent_checkpoint:
            raise ConfigError("a training job names a parent but carries no parent checkpoint")
        if self.zero_shot_only and self.config.train.zero_shot_steps < 1:
            raise ConfigError("a zero-shot job needs train.zero_shot_steps >= 1")
        if self.out_dir is not None and (shown := not_utf8(self.out_dir)) is not None:
            raise ConfigError(utf8_refusal(shown, "the output folder"))

    @property
    def seed(self) -> int:
        """The training's one seed."""
        return self.config.seed

    @property
    def inherits(self) -> bool:
        """True for a warm start from a parent's policy."""
        return bool(self.parent_checkpoint)

    def total_steps(self) -> int:
        """Env steps to train: train.total_steps, or train.inherited_steps for a warm start
        (0 there means the same as total_steps)."""
        t = self.config.train
        return t.inherited_steps if self.inherits and t.inherited_steps > 0 else t.total_steps

    def to_dict(self) -> dict[str, Any]:
        """Plain data (the config as a nested mapping, the parent checkpoint as base64 text);
        `from_dict` reads it back."""
        return {"config": cfg.to_dict(self.config), "xml": self.xml, "name": self.name,
                "device": self.device, "out_dir": self.out_dir,
                "parent_checkpoint": base64.b64encode(self.parent_checkpoint).decode("ascii"),
                "parent_id": self.parent_id, "brain_version": self.brain_version,
                "zero_shot_only": self.zero_shot_only}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainJob:
        """The job `to_dict` wrote."""
        parent = base64.b64decode(data.get("parent_checkpoint", "") or "")
        return cls(**{**data, "config": cfg.from_dict(data["config"]),
                      "parent_checkpoint": parent})


def make_job(run: cfg.RunConfig, seed: int, xml: str, **fields: Any) -> TrainJob:
    """The job of training `xml` with `seed` under the run config `run`: the run's terrain seed
    (a world's terrain_seed of -1 means the run's `seed`) is resolved into the task first, then the
    config's seed becomes the training's, so every creature of a run meets the same terrain
    whatever its own seed (RunConfig.training_task)."""
    config = dataclasses.replace(run, task=run.training_task(), seed=int(seed))
    return TrainJob(config=config, xml=xml, **fields)
