"""The run's population brain (evolution.brain=shared): its versions, merges and probes.

The engine asks `RunBrain` what a new training starts from (the current version's bytes: they
travel in the job, so a Ray node needs no shared filesystem), hands it every finished training
to merge back (darlei/rl/brain.py's arithmetic), and runs the probes it asks for: the zero-shot
fitness of every `brain_probe_every`-th version (and of version 0 and the last) on the run's
held-out bodies, random creatures drawn from `derive_seed(seed, "held_out")` that never train.

Versions are written atomically and then recorded with their checksum in the store
(darlei/store/brains.py); a merge is recorded by the version it makes, so a training finished
but not merged when the engine died is merged when the run resumes, in completion order. A
version whose file is missing or fails its checksum is marked damaged, said in one line, and
the run goes on from the last good one. With one worker the brain's history depends only on
the seed, like the rest of the run.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

from darlei import config as cfg
from darlei.errors import CheckpointError
from darlei.io import write_atomic
from darlei.seeding import derive_seed
from darlei.store import brains
from darlei.store.artifacts import RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord

PROBE_JOB = "brain/v{version:05d}/{body}"
"""The executor name of a probe of one version on one held-out body."""


@dataclass(frozen=True)
class Current:
    """The version a training starts from."""

    version: int
    data: bytes


class RunBrain:
    """The brain of one brain run; see the module docstring."""

    def __init__(self, layout: RunLayout, store: Store, config: cfg.RunConfig) -> None:
        self.layout, self.store, self.config = layout, store, config
        self.ev = config.evolution
        self._held_out: list[tuple[str, str]] | None = None
        self.events: list[str] = []
        """Lines for the engine to show (a damaged version, a merge that could not be made)."""

    # -- versions -----------------------------------------------------------------------------

    def _path(self, version: int):
        return self.layout.run_dir / brains.version_file(version)

    def _write(self, version: int, data: bytes, *, base: int | None, started_from: int | None,
               agent_id: str | None, env_steps: int) -> None:
        path = self._path(version)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda tmp: tmp.write_bytes(data))
        brains.add_version(self.store, brains.BrainVersion(
            version=version, sha256=hashlib.sha256(data).hexdigest(), size=len(data),
            base=base, started_from=started_from, agent_id=agent_id, env_steps=env_steps,
            created_at=time.time()))

    def _read(self, v: brains.BrainVersion) -> bytes | None:
        """The bytes of version `v`, or None (and it is marked damaged, with a line) when its
        file is missing or fails its checksum."""
        try:
            data = self._path(v.version).read_bytes()
        except OSError as e:
            why = f"its file cannot be read ({e.strerror or e})"
        else:
            if len(data) == v.size and hashlib.sha256(data).hexdigest() == v.sha256:
                return data
            why = "its file fails its checksum"
        brains.mark_damaged(self.store, v.version)
        self.events.append(f"brain v{v.version:05d} is damaged ({why}); the run goes on from "
                           "the last good version")
        return None

    def start(self, records: list[AgentRecord]) -> None:
        """Make version 0 if there is none (for the first initial agent's body), probe it, and
        merge the trainings an earlier engine finished but did not merge."""
        if not brains.versions(self.store):
            from darlei.errors import GenomeError, ModelError
            from darlei.morphology.mjcf import genome_xml
            from darlei.rl.brain import fresh_brain

            for rec in sorted(records, key=lambda r: r.created):  # the first body it can take
                try:
                    data = fresh_brain(self.config, genome_xml(rec.genome_json,
                                                               self.config.morphology))
                    break
                except (GenomeError, ModelError):
                    continue
            else:
                raise CheckpointError("the brain's network takes none of the initial bodies "
                                      "(ppo.limbs.max_joints?)")
            self._write(0, data, base=None, started_from=None, agent_id=None, env_steps=0)
            self._queue_probes(0)
        merged = {v.agent_id for v in brains.versions(self.store)}
        late = sorted((r for r in records if r.status == "done" and r.result is not None
                       and r.result.brain_version is not None and r.id not in merged),
                      key=lambda r: r.order if r.order is not None else -1)
        for rec in late:
            self.merge(rec)

    def current(self) -> Current:
        """The last good version (version 0 at least exists once `start` ran)."""
        for v in reversed(brains.versions(self.store)):
            if v.status != "ok":
                continue
            data = self._read(v)
            if data is not None:
                return Current(v.version, data)
        raise CheckpointError("every version of the run's brain is damaged or missing; "
                              f"restore {self.layout.run_dir / brains.BRAIN_DIR} or start anew")

    def merge(self, rec: AgentRecord) -> str:
        """Merge the finished training of `rec` into the current version; what happened, in one
        line (a merge that cannot be made is said and skipped: the run goes on)."""
        from darlei.rl.brain import merge

        started = rec.result.brain_version if rec.result is not None else None
        if started is None:
            return ""
        by_version = {v.version: v for v in brains.versions(self.store)}
        start = by_version.get(started)
        start_data = self._read(start) if start is not None and start.status == "ok" else None
        try:
            child = (self.layout.agent_dir(rec.id) / "checkpoint.pt").read_bytes()
        except OSError as e:
            return self._skip(rec, f"its checkpoint cannot be read ({e.strerror or e})")
        if start_data is None:
            return self._skip(rec, f"the version it started from, v{started:05d}, is gone")
        try:
            base = self.current()
            version = max(by_version) + 1
            data = merge(base.data, start_data, child, self.ev.brain_rate, version,
                         keep_exploration=self.ev.brain_exploration == "fresh")
        except CheckpointError as e:
            return self._skip(rec, str(e))
        steps = by_version[base.version].env_steps + int(rec.env_steps or 0)
        self._write(version, data, base=base.version, started_from=started, agent_id=rec.id,
                    env_steps=steps)
        last = version >= self._last_version()
        if version % self.ev.brain_probe_every == 0 or last:
            self._queue_probes(version)
        return f"brain v{version:05d} = v{base.version:05d} + {rec.id}"

    def _skip(self, rec: AgentRecord, why: str) -> str:
        line = f"{rec.id} not merged into the brain: {why}"
        self.events.append(line)
        return line

    def _last_version(self) -> int:
        """The number of the version the last agent's merge makes (one merge per agent)."""
        from darlei.evolution.selection import total_agents

        return total_agents(self.ev)

    def finish(self, records: list[AgentRecord]) -> None:
        """At the end of a run: the last version is probed, whichever number it has (failed
        agents make no version)."""
        good = [v for v in brains.versions(self.store) if v.status == "ok"]
        if good and not any(p.version == good[-1].version for p in brains.probes(self.store)):
            self._queue_probes(good[-1].version)

    # -- probes -------------------------------------------------------------------------------

    def held_out(self) -> list[tuple[str, str]]:
        """(id, MJCF) of the held-out bodies: random creatures of the run's design space."""
        if self._held_out is None:
            from darlei.morphology.mjcf import to_xml
            from darlei.morphology.sample import initial_pool

            if self.ev.brain_held_out < 1:
                self._held_out = []
            else:
                pool = initial_pool(self.config.morphology, self.ev.brain_held_out,
                                    derive_seed(self.config.seed, "held_out"), id_prefix="h")
                self._held_out = [(g.id, to_xml(g, self.config.morphology)) for g in pool]
        return self._held_out

    def _queue_probes(self, version: int) -> None:
        if self.ev.brain_held_out > 0 and self.ev.brain_zero_shot_steps > 0:
            brains.add_probes(self.store, version, [b for b, _ in self.held_out()])

    def pending_probes(self) -> list[tuple[int, str]]:
        """(version, body) of the probes not yet done, oldest version first."""
        return [(p.version, p.body) for p in brains.probes(self.store) if p.status == "pending"]

    def probe_data(self, version: int) -> bytes | None:
        """The bytes of `version` for a probe (None: damaged, and the probe is failed)."""
        v = next((v for v in brains.versions(self.store) if v.version == version), None)
        return self._read(v) if v is not None and v.status == "ok" else None
