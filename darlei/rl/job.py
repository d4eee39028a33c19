"""The typed job "train one creature": everything a training needs, and nothing else.

A job crosses process boundaries (the evolution's worker processes, later Ray tasks), so it is
plain data: a model as MJCF text or a genome as JSON, the run's config, the training seed, the
torch device and, when artifacts should be written, the folder for them.
"""

from __future__ import annotations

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

    def __post_init__(self) -> None:
        if bool(self.xml) == bool(self.genome_json):
            raise ConfigError("a training job needs exactly one of an MJCF text or a genome")

    def model_xml(self) -> str:
        """The creature's MJCF (built from the genome with the config's morphology)."""
        if self.xml:
            return self.xml
        from darlei.morphology.genome import Genome
        from darlei.morphology.mjcf import to_xml

        return to_xml(Genome.from_json(self.genome_json), self.config.morphology)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (the config as a nested mapping); `from_dict` reads it back."""
        return {"config": cfg.to_dict(self.config), "seed": self.seed, "xml": self.xml,
                "genome_json": self.genome_json, "name": self.name, "device": self.device,
                "out_dir": self.out_dir}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainJob:
        """The job `to_dict` wrote."""
        return cls(**{**data, "config": cfg.from_dict(data["config"]), "seed": int(data["seed"])})
