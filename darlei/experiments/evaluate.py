"""Do evolved bodies learn new tasks well? Train chosen agents from scratch on evaluation tasks.

`darlei evaluate RUN_DIR --tasks T1,T2 --steps N --seeds S` trains each chosen agent's body S
times on each task (the run's stored config with `task.world=<task>` and
`train.total_steps=N`), each training with a seed of its own (`derive_seed(run seed,
"evaluate", agent, task, k)`), and stores every result in the run's store
(`darlei.store.evaluations`), so an interrupted evaluation resumes where it stopped.
`darlei.analysis.evaluation` turns the rows into the transfer table and the learning curves.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from darlei import config as cfg
from darlei.config.schema import MAX_STEPS
from darlei.contracts.job import make_job
from darlei.errors import ConfigError, RunError
from darlei.execution.batch import Planned, Progress, run_batch, worker_config
from darlei.execution.executors import Executor, LocalExecutor, Outcome
from darlei.experiments.choice import choose, models
from darlei.seeding import derive_seed
from darlei.store import evaluations
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.evaluations import EvalKey


def known_tasks() -> tuple[str, ...]:
    """The task names `task.world` accepts (the training worlds and the evaluation tasks)."""
    from darlei.registry import WORLDS

    return WORLDS.names()


def parse_tasks(text: str) -> tuple[str, ...]:
    """'flat,variable' -> ('flat', 'variable'); ConfigError naming an unknown task."""
    return check_tasks([p.strip() for p in text.split(",") if p.strip()])


def check_tasks(names: Sequence[str]) -> tuple[str, ...]:
    """`names` without repeats; ConfigError for none or an unknown one, listing the known."""
    known = known_tasks()
    if not names:
        raise ConfigError(f"--tasks needs at least one task (known: {', '.join(known)})")
    for name in names:
        if name not in known:
            raise ConfigError(f"--tasks: unknown task {name!r} (known: {', '.join(known)})")
    return tuple(dict.fromkeys(names))


def parse_steps(text: str | int) -> int:
    """'1e6', '1_000_000' or 1000000 -> 1000000; ConfigError unless a whole number >= 1."""
    try:
        value = float(str(text).replace("_", ""))
    except ValueError:
        raise ConfigError(f"--steps must be a number of env steps, got {text!r}") from None
    if not value.is_integer() or value < 1:
        raise ConfigError(f"--steps must be a whole number of env steps >= 1, got {text!r}")
    if value > MAX_STEPS:
        raise ConfigError(f"--steps must be <= {MAX_STEPS:.0e} env steps, got {str(text)[:40]}")
    return int(value)


def seeds_for(run_seed: int, agent_id: str, task: str, count: int) -> list[int]:
    """The training seeds of one agent on one task: index k gives the same seed whatever the
    count or the other tasks."""
    return [derive_seed(run_seed, "evaluate", agent_id, task, k) for k in range(count)]


def plan(run_seed: int, agents: Sequence[str], tasks: Sequence[str], steps: int,
         seeds: int) -> list[EvalKey]:
    """Every training of an evaluation, task by task, agent by agent, seed by seed."""
    return [EvalKey(a, t, steps, k, s) for t in tasks for a in agents
            for k, s in enumerate(seeds_for(run_seed, a, t, seeds))]


def task_config(config: cfg.RunConfig, task: str, steps: int,
                threads: int = 0) -> cfg.RunConfig:
    """The run's config on `task` for `steps` env steps, with `threads` per worker where the
    thread counts are automatic (ConfigError if the task does not fit the run's other
    settings). Each body trains alone, as on DERL's evaluation tasks:
    `task.collisions` is off (a run evolved with agents bumping into each other, the `paper`
    preset, is evaluated without; no world but flat ground allows them)."""
    sets = [f"task.world={task}", f"train.total_steps={steps}", "task.collisions=false"]
    return worker_config(cfg.override(config, sets), threads)


def out_dir(run_dir: Path, key: EvalKey) -> Path:
    """Where the training's checkpoint, curve and TensorBoard logs go."""
    return (RunLayout(run_dir).agent_dir(key.agent_id) / "evaluate" / f"{key.task}-{key.steps}"
            / f"seed-{key.seed_index}")


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during an evaluation: what the store holds now (every finished training)."""

    def __init__(self, stored: int, total: int) -> None:
        super().__init__(f"{stored} of {total}")
        self.stored, self.total = stored, total


def evaluate(run_dir: Path, tasks: Sequence[str], spec: str, steps: int, seeds: int, *,
             workers: int = 1, make_executor: Callable[[int], Executor] | None = None,
             on_event: Callable[[str], None] | None = None,
             on_progress: Callable[[Progress], None] | None = None) -> list[EvalKey]:
    """Train the agents of `spec` on `tasks` (resuming); every training of the plan.

    Holds the run's engine lock: the evolution, `darlei noise` and an evaluation never write at
    once. A training that raises is stored as failed; a rerun trains it again. Ctrl-C raises
    EvaluationInterrupted once the workers are stopped; a full disk an OSError.
    """
    if steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {steps}")
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    tasks = check_tasks(tasks)
    say = on_event or (lambda line: None)
    layout = Store.require(run_dir, new=False)
    Store.open(run_dir, readonly=True).close()  # a store that is not darlei's: before the lock
    with EngineLock(layout, "darlei evaluate"), Store.open(run_dir) as store:
        config = store.config()
        chosen = choose(store.agents(), spec)
        executor = (make_executor or (lambda w: LocalExecutor(w)))(workers)
        with executor:
            threads = executor.threads_per_worker
            configs = {t: task_config(config, t, steps, threads) for t in tasks}  # all checked
            keys = plan(config.seed, [r.id for r in chosen], tasks, steps, seeds)  # first
            evaluations.add_pending(store, keys)
            state = {r.key: r.status for r in evaluations.read(store)}
            todo = [k for k in keys if state.get(k.key) != "done"]
            say(f"{_count(len(chosen), 'agent')} x {_count(len(tasks), 'task')} x "
                f"{_count(seeds, 'seed')}, {steps:,} env steps each: {len(keys) - len(todo)} "
                f"done, {len(todo)} to train")
            genomes, broken = models(chosen, config.morphology)
            for k in [k for k in todo if k.agent_id in broken]:
                evaluations.record(store, k, None, broken[k.agent_id])
                say(f"{k.agent_id} on {k.task} seed {k.seed_index} failed: {broken[k.agent_id]}")
            todo = [k for k in todo if k.agent_id not in broken]
            try:
                _run(executor, store, run_dir, todo, configs, genomes, say, on_progress)
            except KeyboardInterrupt:
                raise EvaluationInterrupted(len(_mine(store, keys, "done")), len(keys)) from None
        finished, failed = _mine(store, keys, "done"), _mine(store, keys, "failed")
    if not finished:
        why = failed[0].failure if failed else "none ran"
        raise RunError(f"no evaluation training finished ({why})")
    return keys


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def _mine(store: Store, keys: Sequence[EvalKey], status: str) -> list[evaluations.Evaluation]:
    """The stored rows of `keys` with `status`."""
    wanted = {k.key for k in keys}
    return [r for r in evaluations.read(store) if r.key in wanted and r.status == status]


def _run(executor: Executor, store: Store, run_dir: Path, todo: list[EvalKey],
         configs: dict[str, cfg.RunConfig], genomes: dict[str, str],
         say: Callable[[str], None], on_progress: Callable[[Progress], None] | None) -> None:
    """Train `todo` (darlei/execution/batch.py); each outcome stored as it arrives."""
    planned = [Planned(f"{k.agent_id}/{k.task}/{k.steps}/{k.seed_index}",
                       make_job(configs[k.task], k.seed, genomes[k.agent_id], name=k.agent_id,
                                out_dir=str(out_dir(run_dir, k))),
                       f"{k.agent_id} on {k.task} seed {k.seed_index}") for k in todo]
    keys = {p.name: k for p, k in zip(planned, todo, strict=True)}
    finished = 0

    def store_outcome(item: Planned, o: Outcome) -> None:
        nonlocal finished
        finished += 1
        if o.ok:
            evaluations.record(store, keys[item.name], o.result)
            say(f"{item.label}: fitness {o.result.fitness:.4g} ({finished}/{len(todo)})")
        else:
            evaluations.record(store, keys[item.name], None, o.error)
            say(f"{item.label} failed: {o.error} ({finished}/{len(todo)})")

    run_batch(executor, planned, store_outcome, on_progress, on_event=say)
