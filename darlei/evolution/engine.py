"""The asynchronous evolution loop: fill free worker slots, record outcomes, make children.

One engine owns a run directory (an flock keeps a second one out) and is the only writer of
its store. The loop:

1. Phase 1: the initial population (P unique genomes from candidate_factor x P candidates) is
   inserted as pending agents of generation 0 and trained by the W slots.
2. Phase 2 starts once every initial agent is done or failed (a failed one no longer blocks the
   run; upstream DARLEI waited for it forever). Whenever a slot is free and fewer than
   P + T x generations agents exist, the engine computes G from the finished agents, draws a
   tournament from the aging window, mutates the winner and submits the child (generation G+1).
3. The run ends when every agent created is done or failed: children still training when the
   last one is made are waited for, not killed (upstream lost them).

Every draw of child number k (its creation index) comes from `rng(seed, "tournament", k)` and
`rng(seed, "mutation", k)`, never from a per-worker seed (upstream's per-worker seeds made
duplicate children), and each agent trains with `derive_seed(seed, "train", id)`. With one
worker, decisions depend only on the seed, so a run killed and resumed makes the same children
as one left alone.

Attempts are counted by what happened to them: a training lost because the engine died or was
interrupted, or to a fault of the machine (memory, threads, descriptors: `darlei.faults`), is
re-queued as a lost attempt and spends no retry (new trainings wait a doubling pause, and a
machine that keeps failing stops the run: `execution/backoff.py`); only a crash, a worker that
died of something else or a timeout under a live engine is a failed attempt that spends one.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from darlei import config as cfg
from darlei.contracts.job import TrainJob, make_job
from darlei.contracts.result import TrainResult
from darlei.errors import (
    ConfigError,
    GenomeError,
    ModelError,
    ResourceError,
    RunError,
    not_utf8,
    utf8_refusal,
)
from darlei.evolution import selection, strategies
from darlei.evolution.brain import PROBE_JOB, RunBrain
from darlei.execution.backoff import MachineFaults
from darlei.execution.batch import worker_config
from darlei.execution.executors import Executor, Handle, Job, Outcome, local_executor
from darlei.execution.worker import JobProgress
from darlei.formatting import duration
from darlei.io import write_atomic
from darlei.registry import SELECTIONS
from darlei.seeding import derive_seed, rng
from darlei.store import brains, retrains
from darlei.store.artifacts import CRASH_LOG, TRAINING_ARTIFACTS, EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord

SLOW_RUN_S = 86_400.0
"""An estimate longer than this (a day) is worth a warning with the ways to go faster."""

NO_ROOM_S = 30.0
"""After this long with nothing running and no slot, the engine says why it waits."""

STALL_S = 600.0
"""A training that reports no progress for this long is named as stalled (a frozen or stopped
worker, a node that stopped answering): each update reports, seconds apart."""

FINALIST_JOB = "{agent}/finalist/{seed}"
"""The executor name of an extra training of a close tournament's winner (finalist_seeds)."""
MAX_DRAWS = 100
"""Tournaments drawn for one child before the run gives up (every winner failed to mutate)."""

EXECUTION_FIELDS = ("workers", "gpus", "workers_per_gpu", "max_retries", "job_timeout_s")
"""Evolution fields a resumed run may change: where and how it runs, not what it computes."""


@dataclass(frozen=True)
class Snapshot:
    """Where a run stands, for progress displays and `darlei status`."""

    total: int
    """Agents the run will create in all."""
    created: int
    done: int
    failed: int
    running: int
    pending: int
    generation: int
    """Current G = floor((Q - P) / T) of the aging window."""
    best_id: str | None
    best_fitness: float | None
    elapsed_s: float
    """Seconds since this engine started."""
    event: str = ""
    """The last thing that happened, one line."""
    steps_total: int = 0
    """Env steps of the whole run (children that inherit train train.inherited_steps)."""
    steps_settled: int = 0
    """Env steps of the agents finished (failed ones count as settled: nothing left to do)."""
    in_flight: tuple[tuple[str, int], ...] = ()
    """(agent id, env steps done) of every running training that reported progress."""
    steps_per_s: float | None = None
    """Env steps per second of all running trainings together (None before any report)."""
    slots: int = 0
    """Trainings the executor runs at once (0: unknown)."""

    @property
    def finished(self) -> int:
        return self.done + self.failed

    @property
    def steps_done(self) -> int:
        """Env steps behind us: finished agents and the trainings in flight."""
        return self.steps_settled + sum(s for _, s in self.in_flight)

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the measured throughput (None before it is measured): the mean rate
        of a running training times the trainings that will run at once (the slots, or the
        agents left when fewer), so slots that wait (the last initial agents train before any
        child is made) do not stretch the estimate of the rest of the run."""
        if not self.steps_per_s:
            return None
        rate = self.steps_per_s
        running = len(self.in_flight)
        if self.slots and running:
            rate *= max(running, min(self.slots, self.total - self.finished)) / running
        return max(0.0, self.steps_total - self.steps_done) / rate

    def progress_line(self) -> str:
        """'12/25 agents, 3.4M/25.0M env steps, 24.1k steps/s, ETA 14.2 min'."""
        rate = f"{self.steps_per_s / 1e3:.1f}k steps/s" if self.steps_per_s else "- steps/s"
        return (f"{self.finished}/{self.total} agents, {self.steps_done / 1e6:.1f}M/"
                f"{self.steps_total / 1e6:.1f}M env steps, {rate}, ETA {duration(self.eta_s)}")


ProgressFn = Callable[[Snapshot], None]


def child_id(index: int) -> str:
    """Id of the agent created with sequence number `index` in phase 2."""
    return f"c{index:05d}"


def execution_config(config: cfg.RunConfig, *, resumed: bool = True,
                     **fields: object) -> cfg.RunConfig:
    """`config` with the given execution fields of its evolution section replaced (None: kept)."""
    unknown = set(fields) - set(EXECUTION_FIELDS)
    if unknown and resumed:
        raise RunError(f"a resumed run cannot change evolution.{sorted(unknown)[0]}")
    if unknown:
        name = sorted(unknown)[0]
        raise ConfigError(f"execution holds where a run runs ({', '.join(EXECUTION_FIELDS)}), "
                          f"not evolution.{name}: set it in the config (evolution.{name})")
    for name, value in fields.items():
        if value is not None:
            config = cfg.set_path(config, f"evolution.{name}", value)
    return config


class Engine:
    """Runs (or resumes) the evolution of one run directory; see the module docstring."""

    def __init__(self, run_dir: Path, config: cfg.RunConfig, store: Store, executor: Executor,
                 on_progress: ProgressFn | None = None, stall_s: float = STALL_S,
                 faults: MachineFaults | None = None) -> None:
        self.layout = RunLayout(run_dir)
        self.faults = faults or MachineFaults()
        """The machine's faults in a row, and the pause they put on new trainings."""
        self.config = config
        self.store = store
        self.executor = executor
        self.on_progress = on_progress
        self.in_flight: dict[str, Handle] = {}
        """Running jobs by name: an agent's id, or a finalist retraining's FINALIST_JOB name."""
        self.finalist_jobs: dict[str, tuple[str, int]] = {}
        """Running finalist retrainings: job name -> (agent id, seed)."""
        self.started = time.time()
        self.event = ""
        self.warned_slow = False
        self.stall_s = stall_s
        self._no_room_since: float | None = None
        """Since when nothing has run and no slot was free (None: something runs)."""
        self._said_waiting = False
        self._stalled: dict[str, float] = {}
        """Running jobs warned of as stalled -> the time.monotonic() of their last sign of life
        then."""
        self._heard: dict[str, tuple[float, float]] = {}
        """Running jobs -> (the time stamp of their last progress report, time.monotonic() when
        the engine first saw it)."""
        self._slots_seen = -1
        self._slots_max = 0
        ev = config.evolution
        self.total = selection.total_agents(ev)
        self._job_config = worker_config(config, executor.threads_per_worker)
        self.brain = RunBrain(self.layout, store, config) if ev.brain == "shared" else None
        """The population brain of a brain run (evolution.brain=shared), else None."""
        self.probe_jobs: dict[str, tuple[int, str]] = {}
        """Running probes of the brain: job name -> (version, held-out body)."""

    # -- the loop -----------------------------------------------------------------------------

    def run(self, resumed: bool = False) -> Snapshot:
        lost = self.store.agents("running")
        for r in lost:  # their trainings died with the last engine: lost, not failed
            self.store.mark_pending(r.id, lost=True)
        self._emit(f"resumed ({len(lost)} lost trainings re-queued)" if resumed else "started")
        if self.brain is not None:
            self.brain.start(self.store.agents())
            self._brain_events()
        trained = False
        while True:
            while not self.faults.wait_s() and self.executor.free_slots() > 0:
                if self._submit_probe():
                    continue
                rec = self._next_pending() or self._make_child()
                if rec is None:
                    break
                self._submit(rec)
            trained = trained or bool(self.in_flight)
            if not self.in_flight:
                if pause := self.faults.wait_s():  # after a fault of the machine
                    time.sleep(min(pause, 1.0))
                    self._emit()
                    continue
                if self.brain is not None and self.executor.free_slots() > 0:
                    self.brain.finish(self.store.agents())
                    if self.brain.pending_probes():
                        continue  # the last version's probes, then the run is done
                if self.executor.free_slots() > 0:
                    break  # a free slot found nothing to run or to make: the run is done
                self.executor.wait(1.0)  # no room now (a cluster between nodes): wait for it
                self._say_why_waiting()
                self._emit()
                continue
            self._no_room_since = None
            for outcome in self.executor.wait(1.0):
                self._record(outcome)
            self._warn_if_stalled()
            self._warn_if_slow(self._emit())
        if resumed and not trained:
            return self._emit(f"the run was already finished ({self.store.count()} agents): "
                              "nothing left to train")
        return self._emit("finished")

    def _next_pending(self) -> AgentRecord | None:
        return next((r for r in self.store.agents("pending") if r.id not in self.in_flight), None)

    def _submit(self, rec: AgentRecord) -> None:
        seed = self.config.seed
        adir = self.layout.agent_dir(rec.id)
        adir.mkdir(parents=True, exist_ok=True)
        gfile = self.layout.genome_file(rec.id)
        if not gfile.exists():
            gfile.write_text(rec.genome_json)
        parent, note = self._parent_policy(rec)
        version = None
        if self.brain is not None:
            current = self.brain.current()
            self._brain_events()
            parent, version = current.data, current.version
            note = f", from brain v{version:05d}"
        try:
            job = Job(rec.id, self._job(rec, derive_seed(seed, "train", rec.id), adir, parent,
                                        version))
        except ResourceError as e:  # no memory to build its MJCF here: the machine's, it waits
            self.event = self.faults.fault(e.errno or 0, str(e), f"{rec.id} (its MJCF)")
            return
        except (GenomeError, ModelError) as e:  # its MJCF cannot be built: final, no retry
            self.store.mark_running(rec.id, "engine", time.time())
            self.store.mark_failed(rec.id, f"{type(e).__name__}: {e}")
            self.event = f"{rec.id} failed: {type(e).__name__}: {e}"
            return
        handle = self.executor.submit(job)
        self.store.mark_running(rec.id, handle.worker, handle.started_at)
        self.in_flight[rec.id] = handle
        self.event = f"{rec.id} started on {handle.worker}{note}"

    def _job(self, rec: AgentRecord, seed: int, out: Path, parent: bytes,
             brain_version: int | None = None) -> TrainJob:
        """The training job of `rec` with `seed`, its artifacts in `out` (a brain run's: from
        brain version `brain_version`, whose bytes `parent` holds)."""
        from darlei.morphology.mjcf import genome_xml

        xml = genome_xml(rec.genome_json, self.config.morphology)
        if brain_version is None:
            return make_job(self._job_config, seed, xml, name=rec.id, out_dir=str(out),
                            parent_checkpoint=parent,
                            parent_id=(rec.parent_id or "") if parent else "")
        self._check_body(xml)
        return make_job(self._brain_config(), seed, xml, name=rec.id, out_dir=str(out),
                        parent_checkpoint=parent, parent_id=f"brain v{brain_version:05d}",
                        brain_version=brain_version)

    def _brain_config(self) -> cfg.RunConfig:
        """A brain run's job config: the zero-shot measure of the starting brain is on."""
        train = dataclasses.replace(self._job_config.train,
                                    zero_shot_steps=self.config.evolution.brain_zero_shot_steps)
        return dataclasses.replace(self._job_config, train=train)

    def _check_body(self, xml: str) -> None:
        """ModelError before any training for a body the brain's network cannot take (more
        limbs or joints per limb than it was built for)."""
        from darlei.tasks.tokens import layout_from_xml

        opts = self.config.ppo.network_options
        layout_from_xml(xml, max_joints=getattr(opts, "max_joints", 2),
                        max_limbs=getattr(opts, "max_limbs", None))

    # -- the population brain (evolution.brain=shared) -----------------------------------------

    def _brain_events(self) -> None:
        """Show what the brain had to say (a damaged version, a merge skipped)."""
        assert self.brain is not None
        for line in self.brain.events:
            self._emit(line)
        self.brain.events.clear()

    def _submit_probe(self) -> bool:
        """Submit one pending probe of the brain on a held-out body; False when none waits."""
        if self.brain is None:
            return False
        running = set(self.probe_jobs.values())
        todo = [p for p in self.brain.pending_probes() if p not in running]
        if not todo:
            return False
        version, body = todo[0]
        data = self.brain.probe_data(version)
        self._brain_events()
        if data is None:
            brains.record_probe(self.store, version, body, None, None,
                                f"brain v{version:05d} is damaged")
            return True
        xml = dict(self.brain.held_out())[body]
        name = PROBE_JOB.format(version=version, body=body)
        job = make_job(self._brain_config(), derive_seed(self.config.seed, "probe", body), xml,
                       name=name, parent_checkpoint=data, parent_id=f"brain v{version:05d}",
                       brain_version=version, zero_shot_only=True)
        self.in_flight[name] = self.executor.submit(Job(name, job))
        self.probe_jobs[name] = (version, body)
        self.event = f"probing brain v{version:05d} on held-out body {body}"
        return True

    def _record_probe(self, o: Outcome) -> None:
        """Store a probe's zero-shot fitness; after a machine fault the probe stays pending (it
        runs again after the pause, or the run stops: MachineFaults), any other failure is
        stored."""
        self.in_flight.pop(o.agent_id, None)
        version, body = self.probe_jobs.pop(o.agent_id)
        if o.machine_errno:
            self.event = self.faults.fault(o.machine_errno, o.error or "",
                                           f"the brain's probe on {body} on {o.worker}")
            return
        if o.ok:
            self.faults.success()
            brains.record_probe(self.store, version, body, float(o.result.fitness),
                                int(o.result.env_steps))
            self.event = (f"brain v{version:05d} on held-out {body}: zero-shot fitness "
                          f"{o.result.fitness:.4g}")
        else:
            brains.record_probe(self.store, version, body, None, None, o.error or "failed")
            self.event = f"probe of brain v{version:05d} on {body} failed: {o.error}"

    def _parent_policy(self, rec: AgentRecord) -> tuple[bytes, str]:
        """(the bytes of the parent's checkpoint, a note for the event line) for a child that
        inherits (evolution.inherit = parent), read here because a remote worker shares no
        filesystem with the run. No bytes: a fresh policy (inherit = none, an initial agent, or
        a parent that left no readable checkpoint; that child's inherited_from stays empty)."""
        if self.config.evolution.inherit != "parent" or rec.parent_id is None:
            return b"", ""
        from darlei.errors import CheckpointError
        from darlei.rl.checkpoint import read_checkpoint

        path = self.layout.agent_dir(rec.parent_id) / "checkpoint.pt"
        try:
            read_checkpoint(path)
            return path.read_bytes(), f", inheriting {rec.parent_id}'s policy"
        except (CheckpointError, OSError) as e:
            return b"", f", from scratch ({rec.parent_id} left no usable checkpoint: {e})"

    def _record(self, o: Outcome) -> None:
        if o.agent_id in self.finalist_jobs:
            self._record_finalist(o)
            return
        if o.agent_id in self.probe_jobs:
            self._record_probe(o)
            return
        self.in_flight.pop(o.agent_id, None)
        if o.ok:
            result: TrainResult = o.result
            if o.artifacts:
                result = self._write_artifacts(o.agent_id, result, o.artifacts)
            if not math.isfinite(result.fitness):
                self.store.mark_failed(o.agent_id, "training gave no finite fitness", o.finished_at)
                self.event = f"{o.agent_id} failed: no finite fitness"
                return
            self.store.mark_done(o.agent_id, result, o.finished_at)
            self.faults.success()
            self.event = f"{o.agent_id} done: fitness {result.fitness:.4g}"
            if self.brain is not None:
                merged = self.brain.merge(self.store.agent(o.agent_id))
                self.brain.events = [e for e in self.brain.events if e != merged]
                zero = result.zero_shot_fitness
                shot = f" (zero-shot {zero:.4g})" if math.isfinite(zero) else ""
                self.event += f"{shot}; {merged}" if merged else shot
            return
        if o.detail:
            self._log_crash(o)
        if o.machine_errno:  # not the creature's fault nor the attempt's: back to the queue
            self.store.mark_pending(o.agent_id, lost=True)
            self.event = self.faults.fault(o.machine_errno, o.error or "",
                                           f"{o.agent_id} on {o.worker}")
            return
        if not o.retry:
            self.store.mark_failed(o.agent_id, o.error or "unknown failure", o.finished_at)
            self.event = f"{o.agent_id} failed: {o.error}"
            return
        rec = self.store.mark_pending(o.agent_id, failed=True)
        if rec.failed_attempts <= self.config.evolution.max_retries:
            self.event = f"{o.agent_id} retried (failed attempt {rec.failed_attempts}: {o.error})"
        else:
            self.store.mark_failed(o.agent_id, f"{o.error} after {rec.failed_attempts} failed "
                                   "attempts", o.finished_at)
            self.event = f"{o.agent_id} failed: {o.error}"

    # -- close tournaments (evolution.finalist_seeds) -----------------------------------------

    def _finalist_seeds(self, agent_id: str) -> list[int]:
        """The seeds of an agent's extra trainings (the run's own training used another)."""
        n = self.config.evolution.finalist_seeds
        return [derive_seed(self.config.seed, "finalist", agent_id, k) for k in range(1, n)]

    def _finalist_state(self, records: list[AgentRecord]) -> tuple[dict[str, float], set[str]]:
        """(each retrained agent of `records` (the store's, as read for this child): its mean
        fitness over its run training and its finished extra trainings; the agents whose extra
        trainings have all ended)."""
        rows = {(r.agent_id, r.seed): r for r in retrains.read(self.store)}
        fitness: dict[str, float] = {}
        decided: set[str] = set()
        for rec in (r for r in records if r.status == "done"):
            mine = [rows.get((rec.id, s)) for s in self._finalist_seeds(rec.id)]
            if not any(mine):
                continue
            extra = [float(r.fitness) for r in mine if r is not None and r.status == "done"
                     and r.fitness is not None and math.isfinite(r.fitness)]
            if extra and rec.fitness is not None:
                fitness[rec.id] = (float(rec.fitness) + sum(extra)) / (1 + len(extra))
            if all(r is not None and r.status in ("done", "failed") for r in mine):
                decided.add(rec.id)
        return fitness, decided

    def _train_again(self, rec: AgentRecord) -> None:
        """Queue and submit (as slots allow) the extra trainings of a close tournament's
        winner that are neither finished nor running."""
        seeds = self._finalist_seeds(rec.id)
        retrains.add_pending(self.store, [(rec.id, s) for s in seeds])
        state = {(r.agent_id, r.seed): r.status for r in retrains.read(self.store)}
        parent, _ = self._parent_policy(rec)
        started = 0
        for s in seeds:
            name = FINALIST_JOB.format(agent=rec.id, seed=s)
            if state.get((rec.id, s)) in ("done", "failed") or name in self.in_flight:
                continue
            if self.executor.free_slots() <= 0:
                break
            out = self.layout.agent_dir(rec.id) / "finalist" / f"seed-{s}"
            handle = self.executor.submit(Job(name, self._job(rec, s, out, parent)))
            self.in_flight[name] = handle
            self.finalist_jobs[name] = (rec.id, s)
            started += 1
        if started:
            self.event = (f"close tournament: {rec.id} trains again ({len(seeds)} more "
                          f"seed{'s' if len(seeds) > 1 else ''}) before it reproduces")

    def _record_finalist(self, o: Outcome) -> None:
        """Store an extra training's result; after a machine fault the training stays pending
        (it trains again when its tournament is drawn again, or the run stops: MachineFaults),
        any other failure is stored as failed."""
        self.in_flight.pop(o.agent_id, None)
        agent, seed = self.finalist_jobs.pop(o.agent_id)
        if o.machine_errno:
            self.event = self.faults.fault(o.machine_errno, o.error or "",
                                           f"{agent} again on {o.worker}")
            return
        if o.ok:
            self.faults.success()
        if o.ok and math.isfinite(o.result.fitness):
            retrains.record(self.store, agent, seed, o.result)
            self.event = f"{agent} trained again: fitness {o.result.fitness:.4g}"
        else:
            retrains.record(self.store, agent, seed, None, o.error or "no finite fitness")
            self.event = f"{agent} failed to train again: {o.error or 'no finite fitness'}"

    def _log_crash(self, o: Outcome) -> None:
        """Append a crashed attempt's traceback to the agent's crash log (CRASH_LOG)."""
        path = self.layout.agent_dir(o.agent_id) / CRASH_LOG
        path.parent.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(o.finished_at))
        with path.open("a") as f:
            f.write(f"--- {stamp} on {o.worker}: {o.error}\n{o.detail.rstrip()}\n")

    def _write_artifacts(self, agent_id: str, result: TrainResult,
                         files: dict[str, bytes]) -> TrainResult:
        """Write a remote training's files into the agent's folder (the engine is the only
        writer of the run directory); the result then names the local checkpoint."""
        adir = self.layout.agent_dir(agent_id)
        for name in TRAINING_ARTIFACTS:  # what a lost attempt may have left
            (adir / name).unlink(missing_ok=True)
        shutil.rmtree(adir / "tb", ignore_errors=True)
        for rel, data in files.items():
            path = (adir / rel).resolve()
            if adir.resolve() not in path.parents:
                raise RunError(f"a training of {agent_id} returned a file outside its folder: "
                               f"{rel!r}")
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, lambda tmp, data=data: tmp.write_bytes(data))
        checkpoint = adir / "checkpoint.pt"
        return dataclasses.replace(
            result, checkpoint=str(checkpoint) if checkpoint.is_file() else None)

    # -- children -----------------------------------------------------------------------------

    def _make_child(self) -> AgentRecord | None:
        """Insert and return the next child, or None if none may be made now."""
        from darlei.morphology.genome import Genome
        from darlei.morphology.mutate import MutationError, mutate

        index = self.store.next_created()
        if index >= self.total:
            return None
        records = self.store.agents()
        if any(r.generation == 0 and r.status in ("pending", "running") for r in records):
            return None  # tournaments begin once the initial population is finished
        ev, seed = self.config.evolution, self.config.seed
        cid = child_id(index)
        if SELECTIONS.get(ev.selection).info.get("fresh"):  # random_search: no tournament
            return self._fresh_child(index, cid, records)
        sel_rng, mut_rng = rng(seed, "tournament", index), rng(seed, "mutation", index)
        for _ in range(MAX_DRAWS):
            g, win = selection.window(records, ev.population, ev.tournaments_per_generation)
            if not win:
                if self.in_flight:
                    return None  # wait: a finished training may fill the window
                raise RunError("no agent finished training successfully, so there is nothing "
                               "to select from (see `darlei status` for the failures)")
            if ev.finalist_seeds > 1:  # the aging tournament, decided on means when close
                drawn = selection.draw(win, sel_rng, ev.participants)
                parent, again = selection.finalist(drawn, *self._finalist_state(records),
                                                   ev.finalist_margin)
                if again:  # this child waits; the same index redraws the same tournament
                    self._train_again(parent)
                    return None
            else:  # evolution.selection; every draw from sel_rng (docs/evolution.md)
                older = selection.older(records, ev.population, ev.tournaments_per_generation)
                try:
                    parent = strategies.choose_parent(strategies.Pool(tuple(win), tuple(older)),
                                                      sel_rng, ev)
                except strategies.UnreadableGenome as e:  # a window genome the strategy compares
                    self.store.mark_failed(e.agent_id, str(e))
                    records = self.store.agents()
                    continue
            try:
                genome = Genome.from_json(parent.genome_json)
            except GenomeError as e:
                self.store.mark_failed(parent.id, f"stored genome unreadable: {e}")
                records = self.store.agents()
                continue
            try:
                child = mutate(genome, self.config.morphology, mut_rng, cid)
            except MutationError:
                continue
            rec = AgentRecord(id=cid, created=index, generation=g + 1, parent_id=parent.id,
                              mutation=child.mutation, genome_json=child.to_json(),
                              status="pending", created_at=time.time())
            self.store.add([rec])
            self.event = f"{cid} = {child.mutation}({parent.id}), generation {g + 1}"
            return rec
        raise RunError(f"no tournament winner could be mutated in {MAX_DRAWS} draws")

    def _fresh_child(self, index: int, cid: str, records: list[AgentRecord]) -> AgentRecord:
        """Insert child `index` of a fresh strategy (random_search): a body without a parent, of
        the generation a tournament's child would have (so runs compare at equal steps)."""
        ev = self.config.evolution
        g, _ = selection.window(records, ev.population, ev.tournaments_per_generation)
        try:
            genome = SELECTIONS.get(ev.selection).build(self.config.morphology, self.config.seed,
                                                        index, cid)
        except GenomeError as e:
            raise RunError(f"{ev.selection} could not draw child {cid}: {e}") from None
        rec = AgentRecord(id=cid, created=index, generation=g + 1, parent_id=None,
                          mutation=genome.mutation, genome_json=genome.to_json(),
                          status="pending", created_at=time.time())
        self.store.add([rec])
        self.event = f"{cid} = {genome.mutation} body ({genome.num_limbs} limbs), generation {g + 1}"
        return rec

    # -- progress -----------------------------------------------------------------------------

    def _emit(self, event: str | None = None) -> Snapshot:
        if event is not None:
            self.event = event
        if self.executor.slots != self._slots_seen:  # a cluster grows and shrinks
            self._slots_seen = self.executor.slots
            self._slots_max = max(self._slots_max, self._slots_seen)
            self.store.set_live(slots=self._slots_seen, max_slots=self._slots_max)
        snap = snapshot(self.store, self.config, self.started, self.event,
                        self.executor.progress(), self._slots_seen)
        if self.on_progress is not None:
            self.on_progress(snap)
        return snap

    def _say_why_waiting(self) -> None:
        """Once per wait, after NO_ROOM_S with nothing running: what the engine waits for (a
        cluster whose nodes all left is named, not waited on without a word)."""
        now = time.time()
        if self._no_room_since is None:
            self._no_room_since, self._said_waiting = now, False
        if self._said_waiting or now - self._no_room_since < NO_ROOM_S:
            return
        self._said_waiting = True
        why = self.executor.waiting_for() or "no worker slot is free"
        self._emit(f"waiting for {duration(now - self._no_room_since)}: {why}; the run goes on "
                   "when a node joins (Ctrl-C stops it, --resume continues it)")

    def _warn_if_stalled(self) -> None:
        """Once per stall, name a training that has reported nothing for `stall_s`: with
        evolution.job_timeout_s = 0 the engine would otherwise wait for it without a word."""
        now, live = time.monotonic(), self.executor.progress()
        for name, handle in self.in_flight.items():
            report = live[name].at if name in live else None  # heard at, on this clock:
            if report is not None and self._heard.get(name, (None,))[0] != report:
                self._heard[name] = (report, now)  # a wall-clock jump is no stall
            seen = self._heard[name][1] if name in self._heard else handle.started_mono
            if self._stalled.get(name) == seen or now - seen < self.stall_s:
                continue
            self._stalled[name] = seen
            timeout = self.config.evolution.job_timeout_s
            then = (f"it is retried once it runs past evolution.job_timeout_s={timeout:g} s"
                    if timeout > 0 else "the run waits for it: set evolution.job_timeout_s "
                    "(allowed with --resume) to retry such trainings")
            self._emit(f"warning: {name} on {handle.worker} has reported no progress for "
                       f"{duration(now - seen)} (a frozen or stopped worker?); {then}")
        for gone in (self._stalled, self._heard):
            for name in [n for n in gone if n not in self.in_flight]:
                del gone[name]

    def _warn_if_slow(self, snap: Snapshot) -> None:
        """Once, when the measured estimate runs past a day: say so, and how to go faster."""
        if self.warned_slow or snap.eta_s is None or time.time() - self.started < 30:
            return
        self.warned_slow = True
        if snap.eta_s > SLOW_RUN_S:
            self._emit(f"warning: at the measured {snap.steps_per_s:,.0f} env steps/s this run "
                       f"needs about {duration(snap.eta_s)} more; to go faster train on GPUs "
                       "(--gpus 0,1 --workers-per-gpu K, --backend warp), add workers, or "
                       "lower train.total_steps / the population")


def snapshot(store: Store, config: cfg.RunConfig, started: float, event: str = "",
             progress: dict[str, JobProgress] | None = None, slots: int = 0) -> Snapshot:
    """Where the run in `store` stands now (`progress`: the executor's running jobs, `slots`
    how many it runs at once)."""
    with store.snapshot():
        records, counts = store.agents(), store.counts()
    progress = progress or {}
    rates = [p.steps_per_s for p in progress.values() if p.steps_per_s > 0]
    total = selection.total_agents(config.evolution)
    planned = [_budget(config, r.generation) for r in records]
    ev = config.evolution
    g, _ = selection.window(records, ev.population, ev.tournaments_per_generation)
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    best = max(done, key=lambda r: r.fitness, default=None)  # type: ignore[arg-type, return-value]
    return Snapshot(total=total, created=len(records), done=counts["done"],
                    failed=counts["failed"], running=counts["running"],
                    pending=counts["pending"], generation=g,
                    best_id=best.id if best else None,
                    best_fitness=best.fitness if best else None,
                    elapsed_s=time.time() - started, event=event,
                    steps_total=sum(planned) + (total - len(records)) * _budget(config, 1),
                    steps_settled=sum(p for p, r in zip(planned, records, strict=True)
                                      if r.status in ("done", "failed")),
                    in_flight=tuple((a, p.env_steps) for a, p in sorted(progress.items())),
                    steps_per_s=sum(rates) if rates else None, slots=slots)


def _budget(config: cfg.RunConfig, generation: int) -> int:
    """Env steps an agent of `generation` trains for (a child that inherits: its own budget)."""
    t = config.train
    inherits = generation > 0 and config.evolution.inherit == "parent" and t.inherited_steps > 0
    return t.inherited_steps if inherits else t.total_steps


def evolve(run_dir: Path, config: cfg.RunConfig | None = None, *, resume: bool = False,
           execution: dict[str, object] | None = None,
           make_executor: Callable[[cfg.RunConfig], Executor] = local_executor,
           on_progress: ProgressFn | None = None,
           on_start: Callable[[cfg.RunConfig], None] | None = None,
           stall_s: float = STALL_S, faults: MachineFaults | None = None,
           on_sampling: Callable[[int, int], None] | None = None) -> Snapshot:
    """Run a new evolution of `config` in `run_dir`, or resume the one there.

    A resumed run keeps its stored config; `execution` may change only EXECUTION_FIELDS.
    RunError if another engine holds the directory, if a new run's directory already has a
    run, or if a resumed one has none; ResourceError when the machine keeps failing the
    trainings (`faults`: how often and how long it waits). `on_start` sees the effective
    config once it is known; `on_sampling(done, total)` how far a new run's initial population
    is sampled (minutes for a large one).
    """
    run_dir = Path(run_dir)
    if (shown := not_utf8(run_dir)) is not None:  # before anything is sampled or written
        raise ConfigError(utf8_refusal(shown, "the run directory"))
    layout = Store.require(run_dir, new=not resume)
    pool = None
    if not resume:  # everything checked and sampled before anything is written
        if config is None:
            raise RunError("a new run needs a config")
        config = execution_config(config, resumed=False, **(execution or {}))
        _check(config)
        pool = _initial_records(config, on_sampling)
        _check_memory(config, pool)
    with EngineLock(layout, "darlei evolve"):
        if resume:
            store = Store.open(run_dir)
            config = execution_config(store.config(), **(execution or {}))
            _check(config)
        else:
            assert config is not None
            store = Store.create(run_dir, config)
        try:
            if store.count() == 0:  # new, or killed between creating the store and this
                store.add(pool if pool is not None else _initial_records(config, on_sampling))
            if on_start is not None:
                on_start(config)
            with make_executor(config) as executor:
                return Engine(run_dir, config, store, executor, on_progress,
                              stall_s, faults).run(resumed=resume)
        finally:
            store.close()


def _check(config: cfg.RunConfig) -> None:
    """What the config's own checks cannot know: a backend that cannot run on this machine
    fails now, not once per agent inside the workers; morphology values no genome may hold; a
    fitness measure reading a figure its trainings will not have."""
    from darlei.morphology.validate import check_config
    from darlei.rl.fitness import check_measure
    from darlei.sim import resolve_backend

    check_config(config.morphology)
    resolve_backend(config.task.backend)
    check_measure(config.train)


def _check_memory(config: cfg.RunConfig, pool: list[AgentRecord]) -> None:
    """ConfigError before anything is written when the CPU simulators of all workers together
    would not fit in the machine's free memory (checked on the initial creature with the most
    limbs; children grow by at most a limb or two)."""
    from darlei.sim import resolve_backend

    if not pool or resolve_backend(config.task.backend) != "cpu":
        return
    from darlei.morphology.genome import Genome
    from darlei.morphology.mjcf import to_xml
    from darlei.rl.footprint import check_training
    from darlei.sim.mujoco_cpu import check_memory
    from darlei.tasks.arena import build_arena
    from darlei.tasks.body import load_task_body
    from darlei.tasks.observation import obs_dim

    largest = max((Genome.from_json(r.genome_json) for r in pool), key=lambda g: g.num_limbs)
    body = load_task_body(to_xml(largest, config.morphology), config.task)
    arena = build_arena(body, config.task.num_envs, config.task.env_radius,
                        config.task.collisions)
    check_memory(arena.model, arena.num_worlds, persistent=False,
                 batches=config.evolution.workers)
    motors = largest.num_joints  # one motor per joint
    check_training(config.ppo, config.task.num_envs,
                   obs_dim(motors, len(body.feet), config.task.full_foot_wrench),
                   motors, workers=config.evolution.workers)


def _initial_records(config: cfg.RunConfig,
                     progress: Callable[[int, int], None] | None = None) -> list[AgentRecord]:
    """The initial population as pending generation-0 agents."""
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(config.morphology, config.evolution.population, config.seed,
                        progress=progress)
    now = time.time()
    return [AgentRecord(id=g.id, created=i, generation=0, parent_id=None, mutation=None,
                        genome_json=g.to_json(), status="pending", created_at=now)
            for i, g in enumerate(pool)]


def _insert_initial(store: Store, config: cfg.RunConfig) -> None:
    """The initial population as pending generation-0 agents, in one transaction."""
    store.add(_initial_records(config))
