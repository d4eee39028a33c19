"""Which agents of a run a command names (`--agents` of `darlei noise` and `darlei evaluate`)."""

from __future__ import annotations

from collections.abc import Sequence

from darlei.config import MorphologyConfig
from darlei.errors import ConfigError, RunError
from darlei.store.records import AgentRecord

LAST_GENERATION = "last-generation"
"""The --agents value naming the finished agents of the latest generation."""


def choose(records: Sequence[AgentRecord], spec: str, *,
           initial: bool = False) -> list[AgentRecord]:
    """The agents `spec` names: 'best:K' (the K fittest finished ones), 'last-generation' (the
    finished agents of the latest generation that has any, fittest first) or 'id,id,...';
    with `initial`, only among the initial population (generation 0): the bodies chance drew,
    against which the evolved ones are judged (docs/population.md)."""
    if initial:
        records = [r for r in records if r.generation == 0]
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    if not done:
        raise RunError("no agent of the run has finished training yet, so none can be evaluated")
    fittest = sorted(done, key=lambda r: -float(r.fitness))  # type: ignore[arg-type]
    spec = spec.strip()
    if spec == LAST_GENERATION:
        last = max(r.generation for r in done)
        return [r for r in fittest if r.generation == last]
    if spec.startswith("best:"):
        try:
            k = int(spec[5:])
        except ValueError:
            k = 0
        if k < 1:
            raise ConfigError(f"--agents {spec!r}: expected best:K with K >= 1")
        return fittest[:k]
    ids = list(dict.fromkeys(p.strip() for p in spec.split(",") if p.strip()))
    if not ids:
        raise ConfigError(f"--agents needs best:K, {LAST_GENERATION} or agent ids")
    by_id = {r.id: r for r in records}
    for i in ids:
        if i not in by_id:
            where = "the run's initial population" if initial else "the run"
            raise ConfigError(f"--agents: no agent {i!r} in {where}")
        if by_id[i].status != "done" or by_id[i].fitness is None:
            raise ConfigError(f"--agents: agent {i!r} has not finished training "
                              f"(it is {by_id[i].status})")
    return [by_id[i] for i in ids]


def models(chosen: list[AgentRecord], morphology: MorphologyConfig
           ) -> tuple[dict[str, str], dict[str, str]]:
    """(MJCF text by agent id, one-line reason by agent id for the agents whose stored genome
    no longer builds): a job carries MJCF, and a broken genome fails its trainings only."""
    from darlei.errors import GenomeError, ModelError
    from darlei.morphology.mjcf import genome_xml

    xml: dict[str, str] = {}
    broken: dict[str, str] = {}
    for r in chosen:
        try:
            xml[r.id] = genome_xml(r.genome_json, morphology)
        except (GenomeError, ModelError) as e:
            broken[r.id] = f"{type(e).__name__}: {e}"
    return xml, broken
