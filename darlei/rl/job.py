"""The typed job "train one creature": everything a training needs, and nothing else.

A job crosses process boundaries (the evolution's worker processes, later Ray tasks), so it is
plain data: a model as MJCF text or a genome as JSON, the run's config, the training seed, the
torch device and, when artifacts should be written, the folder for them. A warm start carries its
parent's checkpoint as bytes, not as a path: a Ray node shares no filesystem with the engine.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from typing import Any

from darlei import config as cfg
from darlei.errors import ConfigError


@dataclass(frozen=True)
class TrainJob:
    """Train one creature with PPO (see `darlei.rl.train.train`)."""

    config: cfg.RunConfig
    """The run's config: task, PPO and training sections (morphology to build a genome)."""
    seed: int
    """Seed of this training (initialisation, actions, minibatches, resets)."""
    xml: str = ""
    """The creature as MJCF text; give this or `genome_json`."""
    genome_json: str = ""
    """The creature as a UNIMAL genome (`Genome.to_json`); built into MJCF by the trainer."""
    name: str = ""
    """A name for messages (default: the genome's id, or 'model')."""
    device: str | None = None
    """Torch device ('auto', 'cpu', 'cuda:N'); None: the config's train.device."""
    out_dir: str | None = None
    """Folder for checkpoint.pt, curve.json, result.json, model.xml and tb/; None: no files."""
    parent_checkpoint: bytes = b""
    """A warm start: the bytes of the parent's checkpoint.pt, whose policy is mapped onto this
    creature by limb and joint names (`darlei.rl.inherit`); empty: train from scratch."""
    parent_id: str = ""
    """Whose checkpoint `parent_checkpoint` is (recorded in the result as `inherited_from`)."""

    def __post_init__(self) -> None:
        if bool(self.xml) == bool(self.genome_json):
            raise ConfigError("a training job needs exactly one of an MJCF text or a genome")
        if self.parent_id and not self.parent_checkpoint:
            raise ConfigError("a training job names a parent but carries no parent checkpoint")

    @property
    def inherits(self) -> bool:
        """True for a warm start from a parent's policy."""
        return bool(self.parent_checkpoint)

    def total_steps(self) -> int:
        """Env steps to train: train.total_steps, or train.inherited_steps for a warm start
        (0 there means the same as total_steps)."""
        t = self.config.train
        return t.inherited_steps if self.inherits and t.inherited_steps > 0 else t.total_steps

    def model_xml(self) -> str:
        """The creature's MJCF (built from the genome with the config's morphology)."""
        if self.xml:
            return self.xml
        from darlei.morphology.genome import Genome
        from darlei.morphology.mjcf import to_xml

        return to_xml(Genome.from_json(self.genome_json), self.config.morphology)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (the config as a nested mapping, the parent checkpoint as base64 text);
        `from_dict` reads it back."""
        return {"config": cfg.to_dict(self.config), "seed": self.seed, "xml": self.xml,
                "genome_json": self.genome_json, "name": self.name, "device": self.device,
                "out_dir": self.out_dir,
                "parent_checkpoint": base64.b64encode(self.parent_checkpoint).decode("ascii"),
                "parent_id": self.parent_id}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainJob:
        """The job `to_dict` wrote."""
        parent = base64.b64decode(data.get("parent_checkpoint", "") or "")
        return cls(**{**data, "config": cfg.from_dict(data["config"]), "seed": int(data["seed"]),
                      "parent_checkpoint": parent})
