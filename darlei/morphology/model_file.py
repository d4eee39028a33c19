"""Reading a creature from a file: a genome JSON (built into MJCF here) or an MJCF file."""

from __future__ import annotations

from pathlib import Path

from darlei.config import MorphologyConfig
from darlei.errors import ModelError, shown

MAX_PATH = 4096
"""The longest path Linux opens (PATH_MAX): a longer text is no path."""


def read_model_file(path: Path) -> str:
    """The text of a model file; ModelError when it is missing or unreadable."""
    path = Path(path)
    try:
        found = path.is_file()
    except OSError as e:  # a name too long for the filesystem, a loop of symbolic links
        raise ModelError(f"model file {shown(str(path))} cannot be read: {e.strerror}") from None
    if not found:
        raise ModelError(f"model file {path} does not exist")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(f"cannot read model file {path}: {e}") from None


def is_genome_text(path: Path, text: str) -> bool:
    """A genome JSON (by suffix or content) rather than an MJCF file."""
    return Path(path).suffix.lower() == ".json" or text.lstrip().startswith("{")


def load_model_file(path: Path, morphology: MorphologyConfig) -> tuple[str, str]:
    """(name, MJCF text) of a genome JSON or an MJCF file; ModelError otherwise."""
    return read_body(Path(path), morphology)[:2]


def read_body(source: object, morphology: MorphologyConfig) -> tuple[str, str, bool]:
    """(name, MJCF text, whether it came as MJCF) of any body (`load_body`): the task re-times
    darlei's own bodies by design, and says so of one brought as MJCF."""
    from darlei.morphology.genome import Genome
    from darlei.morphology.mjcf import to_xml

    if source is None:
        from importlib.resources import files

        return "quadruped", files("darlei").joinpath("assets/quadruped.xml").read_text(), False
    if isinstance(source, Genome):
        return source.id, to_xml(source, morphology), False
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return "model", source, True
    if isinstance(source, str) and source.lstrip().startswith("{"):
        genome = Genome.from_json(source)
        return genome.id, to_xml(genome, morphology), False
    if isinstance(source, str) and (len(source) > MAX_PATH or "\n" in source or "\0" in source):
        raise ModelError(f"a body is a Genome, MJCF or genome JSON text, or a path to one, got "
                         f"{shown(source)}")  # no path: too long, or several lines
    if not isinstance(source, (str, Path)):
        raise ModelError(f"a body is a Genome, MJCF or genome JSON text, or a path to one, got "
                         f"{type(source).__name__}")
    path = Path(source)
    text = read_model_file(path)
    if is_genome_text(path, text):
        genome = Genome.from_json(text)
        return genome.id, to_xml(genome, morphology), False
    if "<mujoco" in text.lstrip()[:2000]:
        return path.stem, text, True
    raise ModelError(f"model file {path} is neither a genome JSON nor an MJCF (<mujoco>) file")


def load_body(source: object, morphology: MorphologyConfig) -> tuple[str, str]:
    """(name, MJCF text) of any body: a UNIMAL `Genome`, MJCF or genome JSON text, a path to an
    MJCF or genome JSON file, or None (the packaged quadruped); ModelError otherwise."""
    return read_body(source, morphology)[:2]
