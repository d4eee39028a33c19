"""How much of a fitness is the body and how much the training's luck: retrain and compare.

`darlei noise RUN_DIR --agents best:K [--initial] --seeds S` trains each chosen agent (with
`--initial`: chosen among the initial population) S more times, each with a seed of its own
(`derive_seed(run seed, "noise", agent, k)`), on the run's config, and stores the results
(`darlei.store.retrains`), so an interrupted measurement resumes where it stopped. `darlei.analysis.noise` turns them into each agent's spread and the tournament flip
rate.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from darlei.contracts.job import make_job
from darlei.errors import ConfigError, RunError
from darlei.execution.batch import Planned, Progress, run_batch, worker_config
from darlei.execution.executors import Executor, LocalExecutor, Outcome
from darlei.experiments.choice import choose, models
from darlei.store import retrains
from darlei.store.artifacts import EngineLock
from darlei.store.db import Store


def seeds_for(run_seed: int, agent_id: str, count: int) -> list[int]:
    """The retraining seeds of one agent (`darlei.store.retrains.noise_seeds`)."""
    return retrains.noise_seeds(run_seed, agent_id, count)


def measure(run_dir: Path, spec: str, seeds: int, *, workers: int = 1, initial: bool = False,
            make_executor: Callable[[int], Executor] | None = None,
            on_event: Callable[[str], None] | None = None,
            on_progress: Callable[[Progress], None] | None = None) -> list[str]:
    """Retrain the agents of `spec` (among the initial population with `initial`) with `seeds`
    seeds each (resuming); their ids.

    Holds the run's engine lock: the evolution and the measurement never write at once. The
    spreads and the flip rate are computed from the store by `darlei.analysis.noise`.
    """
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    say = on_event or (lambda line: None)
    layout = Store.require(run_dir, new=False)
    Store.open(run_dir, readonly=True).close()  # a store that is not darlei's: before the lock
    with EngineLock(layout, "darlei noise"), Store.open(run_dir) as store:
        config = store.config()
        chosen = choose(store.agents(), spec, initial=initial)
        pairs = [(r.id, s) for r in chosen for s in seeds_for(config.seed, r.id, seeds)]
        retrains.add_pending(store, pairs)
        todo = [(r.agent_id, r.seed) for r in retrains.read(store)
                if r.status != "done" and (r.agent_id, r.seed) in set(pairs)]
        say(f"{len(chosen)} agents x {seeds} seeds: {len(pairs) - len(todo)} done, "
            f"{len(todo)} to train")
        genomes, broken = models(chosen, config.morphology)
        for agent, seed in [p for p in todo if p[0] in broken]:
            retrains.record(store, agent, seed, None, broken[agent])
            say(f"{agent} seed {seed} failed: {broken[agent]}")
        todo = [p for p in todo if p[0] not in broken]
        executor = (make_executor or (lambda w: LocalExecutor(w)))(workers)
        job_config = worker_config(config, executor.threads_per_worker)
        planned = [Planned(f"{agent}/{seed}", make_job(
            job_config, seed, genomes[agent], name=agent,
            out_dir=str(layout.agent_dir(agent) / "noise" / f"seed-{seed}")),
            f"{agent} seed {seed}") for agent, seed in todo]
        pairs_of = dict(zip((p.name for p in planned), todo, strict=True))

        def store_outcome(item: Planned, o: Outcome) -> None:
            agent, seed = pairs_of[item.name]
            if o.ok:
                retrains.record(store, agent, seed, o.result)
                say(f"{item.label}: fitness {o.result.fitness:.4g}")
            else:
                retrains.record(store, agent, seed, None, o.error)
                say(f"{item.label} failed: {o.error}")

        with executor:
            run_batch(executor, planned, store_outcome, on_progress, on_event=say)
        finished = {r.agent_id for r in retrains.read(store) if r.status == "done"}
    if not finished & {r.id for r in chosen}:
        raise RunError("no retraining finished, so there is no spread to show")
    return [r.id for r in chosen]
