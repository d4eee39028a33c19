"""The asynchronous evolution loop: fill free worker slots, record outcomes, make children.

One engine owns a run directory (an flock keeps a second one out) and is the only writer of
its store. The loop:

1. Phase 1: the initial population (P unique genomes from candidate_factor x P candidates) is
   inserted as pending agents of generation 0 and trained by the W slots.
2. Phase 2 starts once every initial agent is done or failed (a failed one no longer blocks the
   run, unlike upstream, spec/darlei.md §5.6). Whenever a slot is free and fewer than
   P + T x generations agents exist, the engine computes G from the finished agents, draws a
   tournament from the aging window, mutates the winner and submits the child (generation G+1).
3. The run ends when every agent created is done or failed: children still training when the
   last one is made are waited for, not killed (upstream lost them, §5.4).

Every draw of child number k (its creation index) comes from `rng(seed, "tournament", k)` and
`rng(seed, "mutation", k)`, never from a per-worker seed (upstream's §5.5 duplicates), and each
agent trains with `derive_seed(seed, "train", id)`. With one worker, decisions depend only on
the seed, so a run killed and resumed makes the same children as one left alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from darlei import config as cfg
from darlei.errors import GenomeError, RunError
from darlei.evolution import selection
from darlei.evolution.executors import Executor, Handle, Job, LocalExecutor, Outcome
from darlei.seeding import derive_seed, rng
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord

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

    @property
    def finished(self) -> int:
        return self.done + self.failed


ProgressFn = Callable[[Snapshot], None]


def child_id(index: int) -> str:
    """Id of the agent created with sequence number `index` in phase 2."""
    return f"c{index:05d}"


def execution_config(config: cfg.RunConfig, **fields: object) -> cfg.RunConfig:
    """`config` with the given execution fields of its evolution section replaced (None: kept)."""
    unknown = set(fields) - set(EXECUTION_FIELDS)
    if unknown:
        raise RunError(f"a resumed run cannot change evolution.{sorted(unknown)[0]}")
    for name, value in fields.items():
        if value is not None:
            config = cfg.set_path(config, f"evolution.{name}", value)
    return config


def local_executor(config: cfg.RunConfig) -> Executor:
    """The default executor of a config: local worker processes (GPU placement if gpus)."""
    ev = config.evolution
    return LocalExecutor(ev.workers, gpus=ev.gpus, workers_per_gpu=ev.workers_per_gpu,
                         job_timeout_s=ev.job_timeout_s)


class Engine:
    """Runs (or resumes) the evolution of one run directory; see the module docstring."""

    def __init__(self, run_dir: Path, config: cfg.RunConfig, store: Store, executor: Executor,
                 on_progress: ProgressFn | None = None) -> None:
        self.layout = RunLayout(run_dir)
        self.config = config
        self.store = store
        self.executor = executor
        self.on_progress = on_progress
        self.in_flight: dict[str, Handle] = {}
        self.started = time.time()
        self.event = ""
        ev = config.evolution
        self.total = selection.total_agents(ev)
        threads = executor.threads_per_worker if isinstance(executor, LocalExecutor) else 0
        train_cfg = config
        if threads and config.train.torch_threads == 0:
            train_cfg = cfg.set_path(train_cfg, "train.torch_threads", threads)
        if threads and config.task.nthread == 0:
            train_cfg = cfg.set_path(train_cfg, "task.nthread", threads)
        self._job_config = cfg.to_dict(train_cfg)

    # -- the loop -----------------------------------------------------------------------------

    def run(self, resumed: bool = False) -> Snapshot:
        lost = self.store.agents("running")
        for r in lost:  # their trainings died with the last engine
            self.store.mark_pending(r.id)
        self._emit(f"resumed ({len(lost)} lost trainings re-queued)" if resumed else "started")
        while True:
            while self.executor.free_slots() > 0:
                rec = self._next_pending() or self._make_child()
                if rec is None:
                    break
                self._submit(rec)
            if not self.in_flight:
                if self._next_pending() is None:
                    break  # nothing running, nothing left to run or to make
                continue
            for outcome in self.executor.wait(1.0):
                self._record(outcome)
            self._emit()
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
        job = Job(rec.id, {"genome_json": rec.genome_json, "config": self._job_config,
                           "seed": derive_seed(seed, "train", rec.id), "agent_dir": str(adir)})
        handle = self.executor.submit(job)
        self.store.mark_running(rec.id, handle.worker, handle.started_at)
        self.in_flight[rec.id] = handle
        self.event = f"{rec.id} started on {handle.worker}"

    def _record(self, o: Outcome) -> None:
        self.in_flight.pop(o.agent_id, None)
        rec = self.store.agent(o.agent_id)
        if o.ok:
            assert o.result is not None
            fitness = o.result.get("fitness")
            if fitness is None or not math.isfinite(float(fitness)):
                self.store.mark_failed(o.agent_id, "training gave no finite fitness", o.finished_at)
                self.event = f"{o.agent_id} failed: no finite fitness"
                return
            self.store.mark_done(o.agent_id, o.result, o.finished_at)
            self.event = f"{o.agent_id} done: fitness {float(fitness):.4g}"
        elif o.retry and rec.attempts <= self.config.evolution.max_retries:
            self.store.mark_pending(o.agent_id)
            self.event = f"{o.agent_id} retried (attempt {rec.attempts} lost: {o.error})"
        else:
            tries = f" after {rec.attempts} attempts" if o.retry else ""
            self.store.mark_failed(o.agent_id, f"{o.error}{tries}", o.finished_at)
            self.event = f"{o.agent_id} failed: {o.error}"

    # -- children -----------------------------------------------------------------------------

    def _make_child(self) -> AgentRecord | None:
        """Insert and return the next child, or None if none may be made now."""
        from darlei.morphology.genome import Genome
        from darlei.morphology.mutate import MutationError, mutate

        index = self.store.count()
        if index >= self.total:
            return None
        records = self.store.agents()
        if any(r.generation == 0 and r.status in ("pending", "running") for r in records):
            return None  # tournaments begin once the initial population is finished
        ev, seed = self.config.evolution, self.config.seed
        sel_rng, mut_rng = rng(seed, "tournament", index), rng(seed, "mutation", index)
        cid = child_id(index)
        for _ in range(MAX_DRAWS):
            g, win = selection.window(records, ev.population, ev.tournaments_per_generation)
            if not win:
                if self.in_flight:
                    return None  # wait: a finished training may fill the window
                raise RunError("no agent finished training successfully, so there is nothing "
                               "to select from (see `darlei status` for the failures)")
            parent = selection.tournament(win, sel_rng, ev.participants)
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

    # -- progress -----------------------------------------------------------------------------

    def _emit(self, event: str | None = None) -> Snapshot:
        if event is not None:
            self.event = event
        snap = snapshot(self.store, self.config, self.started, self.event)
        if self.on_progress is not None:
            self.on_progress(snap)
        return snap


def snapshot(store: Store, config: cfg.RunConfig, started: float, event: str = "") -> Snapshot:
    """Where the run in `store` stands now."""
    records = store.agents()
    counts = {s: 0 for s in ("pending", "running", "done", "failed")}
    for r in records:
        counts[r.status] += 1
    ev = config.evolution
    g, _ = selection.window(records, ev.population, ev.tournaments_per_generation)
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    best = max(done, key=lambda r: r.fitness, default=None)  # type: ignore[arg-type, return-value]
    return Snapshot(total=selection.total_agents(ev), created=len(records), done=counts["done"],
                    failed=counts["failed"], running=counts["running"],
                    pending=counts["pending"], generation=g,
                    best_id=best.id if best else None,
                    best_fitness=best.fitness if best else None,
                    elapsed_s=time.time() - started, event=event)


def evolve(run_dir: Path, config: cfg.RunConfig | None = None, *, resume: bool = False,
           execution: dict[str, object] | None = None,
           make_executor: Callable[[cfg.RunConfig], Executor] = local_executor,
           on_progress: ProgressFn | None = None,
           on_start: Callable[[cfg.RunConfig], None] | None = None) -> Snapshot:
    """Run a new evolution of `config` in `run_dir`, or resume the one there.

    A resumed run keeps its stored config; `execution` may change only EXECUTION_FIELDS.
    RunError if another engine holds the directory, if a new run's directory already has a
    run, or if a resumed one has none. `on_start` sees the effective config once it is known.
    """
    run_dir = Path(run_dir)
    layout = RunLayout(run_dir)
    if not resume and layout.db.exists():
        raise RunError(f"{run_dir} already holds a run (resume it with --resume)")
    if resume and not layout.db.exists():
        raise RunError(f"no run to resume in {run_dir} (missing {layout.db.name})")
    with EngineLock(layout):
        if resume:
            store = Store.open(run_dir)
            config = execution_config(store.config(), **(execution or {}))
            _check(config)
        else:
            if config is None:
                raise RunError("a new run needs a config")
            config = execution_config(config, **(execution or {}))
            _check(config)
            store = Store.create(run_dir, config)
        try:
            if store.count() == 0:
                _insert_initial(store, config)
            if on_start is not None:
                on_start(config)
            with make_executor(config) as executor:
                return Engine(run_dir, config, store, executor, on_progress).run(resumed=resume)
        finally:
            store.close()


def _check(config: cfg.RunConfig) -> None:
    ev = config.evolution
    for name in ("population", "tournaments_per_generation", "participants"):
        if getattr(ev, name) < 1:
            raise RunError(f"evolution.{name} must be >= 1, got {getattr(ev, name)}")
    if ev.generations < 0:
        raise RunError(f"evolution.generations must be >= 0, got {ev.generations}")
    if ev.max_retries < 0:
        raise RunError(f"evolution.max_retries must be >= 0, got {ev.max_retries}")
    # a backend that cannot run here fails now, not once per agent inside the workers
    from darlei.sim import resolve_backend

    resolve_backend(config.task.backend)


def _insert_initial(store: Store, config: cfg.RunConfig) -> None:
    """The initial population as pending generation-0 agents, in one transaction."""
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(config.morphology, config.evolution.population, config.seed)
    now = time.time()
    store.add(AgentRecord(id=g.id, created=i, generation=0, parent_id=None, mutation=None,
                          genome_json=g.to_json(), status="pending", created_at=now)
              for i, g in enumerate(pool))
