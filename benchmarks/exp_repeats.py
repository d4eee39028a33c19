"""Whole evolutions repeated (issue #27): the queue of runs over seeds, one item at a time.

The `population` preset's evolutions for several seeds and arms (aging tournament, random
search, later fitness sharing and the population brain) are hours each on 2 cores, so they run
as a queue in the background, across sittings:

    setsid nohup nice -n 19 python benchmarks/exp_repeats.py loop > runs/repeats/queue.log 2>&1 &
    python benchmarks/exp_repeats.py plan     # the queue, each item's state
    python benchmarks/exp_repeats.py pause    # SIGSTOP the whole queue (for a benchmark)
    python benchmarks/exp_repeats.py resume   # SIGCONT it

`loop` runs `next` in a fresh process until nothing is left, so a change to this file takes
effect at the next item; `next` does the first unfinished item and exits (0: did one, 3:
nothing left). Every item resumes: an evolution with `darlei evolve --resume`, a retraining
through the run's store (`darlei.experiments.noise.measure`). A killed queue starts again with
the same command and skips what is done. The runs live under `--runs` (not committed: a
store with its checkpoints is tens of MB); what the docs need of them is exported into
committed data under `--data` (docs/data/population/, its README.md says what each file holds):

- `evolve ARM seed S`: the evolution, then its run table `runs/ARM-sS.json.gz` (every agent's
  lineage, mutation, status, order, fitness, env steps and genome, and the store's
  retrainings: `darlei.analysis.export`);
- `parents aging seed S` (seeds of `--parents`: the first right after its aging run, the
  others at the end of the queue): every parent of a done child retrained with 2 new seeds
  (`darlei noise`'s seeds), for mutation effects against the parent's unselected fitness;
  then the run table again;
- `evolve brain seed S` (seeds of `--brains`: the first right after its aging run, the
  others at the end of the queue, so as not to hold up the paired verdicts): the first
  population-brain arm (`BRAIN_ARMS`, `evolution.brain_exploration=merged`), then
  `brain experiment seed S`: benchmarks/exp_brain.py against the aging run of the seed, its
  figures into docs/data/brain/exp_brain-sS.json;
- `evolve brainfresh seed S` (seeds of `--fresh`, placed as those of `--brains`, the first
  right after the `brain` arm): the brain arm with `evolution.brain_exploration=fresh`, then
  `brainfresh experiment seed S` (its figures into docs/data/brain/exp_brainfresh-sS.json);
- `verdict seed S` (after both arms of the seed): the 5 best of each run, the best of each of
  its 5 most distinct lineages (`darlei.analysis.frames.distinct_lineage_bests`) and the 5
  best initial bodies retrained with 3 new seeds each, an initial body once, in the aging
  run's store (generation 0 is the same in both arms: checked, genome and fitness); then the
  seed's entry of `verdict.json` and both run tables. `python benchmarks/exp_population.py
  tables docs/data/population/verdict.json` prints the docs' tables from it;
- `evolve sharing seed S`, then `sharing verdict seed S` (seeds of `--sharing`, at the end of
  the queue): fitness sharing (`EXTRA_ARMS`), its groups retrained as the verdict's (an
  initial body that is the aging run's, in the aging store), then added to the seed's entry
  of `verdict.json` beside the aging and random arms.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from darlei.analysis.verdict import SeedVerdict
    from darlei.store.records import AgentRecord
    from darlei.store.retrains import Retrain

RUNS = Path("runs/repeats")
DATA = Path("docs/data/population")
"""Where the committed data go (relative to the repository root the queue runs in)."""
SEEDS = (1, 2, 3, 4, 0)
"""Seed 0's runs of the earlier sittings were lost with their machine: it runs again, last."""
PARENTS = (1, 0)
"""Seeds whose aging run's parents are retrained (seed 1 stands in for seed 0 until it runs)."""
BEST = 5
"""Bodies per verdict group."""
VERDICT_SEEDS = 3
"""New seeds per verdict body."""
PARENT_SEEDS = 2
"""New seeds per parent. All parents are retrained, not a sample: aging seed 1 had 51 parents
for its first 75 children, so about 200-250 for 500 (a simulated run of the schedule: 237),
400-500 trainings at 15-19 s per training per worker, 1 h to 1 h 15 on 2 workers."""
WORKERS = 2

ARMS = {
    "aging": (),
    "random": ("--set", "evolution.selection=random_search"),
}
BRAIN_ARM = ("--set", "ppo.network=limbs", "--set", "evolution.brain=shared")
"""The population-brain arm (issue #28, docs/brain.md): evolved like the aging arm, every agent
starting from the run's brain; its experiment (benchmarks/exp_brain.py) sets it against the
aging run of the same seed."""
BRAIN_SEEDS = (1,)
"""Seeds of the first brain arm (`brain`: evolution.brain_exploration=merged, the default until
its seed-1 run showed the brain's exploration noise shrinking from 1 to 0.01-0.04 and the
children no longer learning, docs/brain.md), right after its seed's aging run."""
FRESH_SEEDS = (1, 2, 3)
"""Seeds of the brain arm as it is now (`brainfresh`: evolution.brain_exploration=fresh, the
noise never merged): the first right after its seed's aging run and `brain` arm, the others
(the spread between brain runs) after every verdict."""
EXTRA_ARMS = {"sharing": ("--set", "evolution.selection=fitness_sharing")}
"""Arms judged beside the pair, at fewer seeds, after everything else (`sharing verdict`)."""
SHARING_SEEDS = (1, 2, 3)
"""Seeds of the fitness-sharing arm (the issue's "at 3 seeds if the time allows")."""
BRAIN_ARMS = {
    "brain": (*BRAIN_ARM, "--set", "evolution.brain_exploration=merged"),
    "brainfresh": (*BRAIN_ARM, "--set", "evolution.brain_exploration=fresh"),
}


@dataclass(frozen=True)
class Settings:
    """Where the queue runs and what it runs (the defaults are the experiment's)."""

    runs: Path = RUNS
    data: Path = DATA
    preset: str = "population"
    seeds: tuple[int, ...] = SEEDS
    parents: tuple[int, ...] = PARENTS
    brains: tuple[int, ...] = BRAIN_SEEDS
    workers: int = WORKERS
    sets: tuple[str, ...] = ()
    """`--set` overrides of every evolution (a test's shorter trainings)."""
    fresh: tuple[int, ...] = FRESH_SEEDS
    sharing: tuple[int, ...] = SHARING_SEEDS


@dataclass(frozen=True)
class Item:
    """One unit of the queue: what to do, and how to tell it is done."""

    name: str
    kind: str  # "evolve", "parents", "verdict", "brain" (the brain experiment) or "judge"
    # (an extra arm's groups added to its seed's verdict)
    arm: str
    seed: int

    def run_dir(self, root: Path, arm: str | None = None) -> Path:
        return root / run_name(arm or self.arm, self.seed)


def run_name(arm: str, seed: int) -> str:
    return f"{arm}-s{seed}"


def queue(settings: Settings = Settings()) -> list[Item]:
    """The items in order: per seed the aging run, the random-search run and the seed's
    verdict, so paired verdicts accumulate seed by seed. The parents' retraining (an hour)
    of the first seed of `parents` follows its aging run, so the mutation effects come early,
    and so do the first seed of `brains` and the seeds of `fresh`; the others come after every
    verdict, so as not to hold up the paired verdict; the extra arms (fitness sharing) come
    last."""
    items, later = [], []
    for seed in settings.seeds:
        items.append(Item(f"evolve aging seed {seed}", "evolve", "aging", seed))
        for arm, seeds in (("brain", settings.brains), ("brainfresh", settings.fresh)):
            if seed in seeds:
                pair = [Item(f"evolve {arm} seed {seed}", "evolve", arm, seed),
                        Item(f"{arm} experiment seed {seed}", "brain", arm, seed)]
                (items if seed == seeds[0] else later).extend(pair)
        if seed in settings.parents:
            parents = Item(f"parents aging seed {seed}", "parents", "aging", seed)
            if seed == settings.parents[0]:
                items.append(parents)
            else:
                later.append(parents)
        items += [Item(f"evolve {arm} seed {seed}", "evolve", arm, seed)
                  for arm in ARMS if arm != "aging"]
        items.append(Item(f"verdict seed {seed}", "verdict", "both", seed))
    extra = [item for seed in settings.sharing if seed in settings.seeds for item in (
        Item(f"evolve sharing seed {seed}", "evolve", "sharing", seed),
        Item(f"sharing verdict seed {seed}", "judge", "sharing", seed))]
    return items + later + extra


def evolution_state(run_dir: Path) -> str:
    """'new', 'finished' or 'partial (D of N)' of a run directory."""
    from darlei.evolution.selection import total_agents
    from darlei.store.db import Store

    if not (run_dir / "population.sqlite").exists() and not run_dir.exists():
        return "new"
    try:
        with Store.open(run_dir, readonly=True) as store:
            counts = store.counts()
            total = total_agents(store.config().evolution)
    except Exception as e:  # noqa: BLE001 - the plan shows any state, a broken one too
        return f"unreadable ({type(e).__name__}: {e})"
    ended = counts["done"] + counts["failed"]
    if ended >= total:
        return "finished"
    return f"partial ({ended} of {total})"


# --- what the retraining items train -----------------------------------------------------


@dataclass(frozen=True)
class Retraining:
    """The bodies one item retrains, per run directory, and the seeds each gets."""

    seeds: int
    per_run: dict[str, list[str]] = field(default_factory=dict)
    """Run name -> agent ids retrained in its store."""


def same_body(a: AgentRecord, b: AgentRecord) -> bool:
    """One body in two runs: the same genome and the same fitness (the same training)."""
    return (a.fitness == b.fitness and a.genome_json and b.genome_json
            and json.loads(a.genome_json) == json.loads(b.genome_json))


def arm_groups(records: list[AgentRecord], best: int = BEST) -> dict[str, list[AgentRecord]]:
    """Group -> the chosen records of one run (fittest first): its `best` best and the best of
    its `best` most distinct lineages."""
    from darlei.analysis import frames

    return {"best": frames.best_agents(records, best),
            "lineages": frames.distinct_lineage_bests(records, best)}


def verdict_groups(aging: list[AgentRecord], random: list[AgentRecord], best: int = BEST
                   ) -> dict[str, dict[str, list[AgentRecord]]]:
    """Arm -> group -> the chosen records: each run's `arm_groups`, and the `best` best
    initial bodies (of the aging run)."""
    from darlei.analysis import frames

    return {"aging": arm_groups(aging, best), "random": arm_groups(random, best),
            "initial": {"best": frames.best_agents([r for r in aging if r.generation == 0],
                                                   best)}}


def home_of(arm: str, record: AgentRecord, aging_by_id: dict[str, AgentRecord],
            seed: int) -> tuple[str, str]:
    """(the run whose store retrains `record`, its body key): an initial body of the random
    run that is the aging run's one is retrained there, once, under its id as key."""
    aging = run_name("aging", seed)
    if arm in ("aging", "initial"):
        return aging, record.id if record.generation == 0 else f"{aging}/{record.id}"
    twin = aging_by_id.get(record.id)
    if record.generation == 0 and twin is not None and same_body(record, twin):
        return aging, record.id
    own = run_name(arm, seed)
    return own, f"{own}/{record.id}"


def verdict_retraining(groups: dict[str, dict[str, list[AgentRecord]]],
                       aging: list[AgentRecord], seed: int) -> Retraining:
    by_id = {r.id: r for r in aging}
    out: dict[str, list[str]] = {}
    for arm, by_group in groups.items():
        for records in by_group.values():
            for r in records:
                home, _ = home_of(arm, r, by_id, seed)
                if r.id not in out.setdefault(home, []):
                    out[home].append(r.id)
    return Retraining(VERDICT_SEEDS, out)


def parents_retraining(aging: list[AgentRecord], seed: int) -> Retraining:
    from darlei.analysis import frames

    return Retraining(PARENT_SEEDS, {run_name("aging", seed): list(frames.parents(aging))})


def _records(run_dir: Path) -> list[AgentRecord]:
    from darlei.store.db import Store

    with Store.open(run_dir, readonly=True) as store:
        return store.agents()


def _retrains(run_dir: Path) -> list[Retrain]:
    from darlei.store import retrains
    from darlei.store.db import Store

    with Store.open(run_dir, readonly=True) as store:
        return retrains.read(store)


def retraining_of(item: Item, root: Path) -> Retraining:
    aging = _records(item.run_dir(root, "aging"))
    if item.kind == "parents":
        return parents_retraining(aging, item.seed)
    if item.kind == "judge":
        return verdict_retraining({item.arm: arm_groups(_records(item.run_dir(root)))}, aging,
                                  item.seed)
    return verdict_retraining(verdict_groups(aging, _records(item.run_dir(root, "random"))),
                              aging, item.seed)


def trainings(plan: Retraining, root: Path) -> tuple[int, int]:
    """(retrainings ended, retrainings asked) of a plan, from the stores."""
    from darlei.experiments.noise import seeds_for
    from darlei.store.db import Store

    ended = asked = 0
    for name, ids in plan.per_run.items():
        with Store.open(root / name, readonly=True) as store:
            seed = store.config().seed
        rows = {(r.agent_id, r.seed): r.status for r in _retrains(root / name)}
        for agent in ids:
            for s in seeds_for(seed, agent, plan.seeds):
                asked += 1
                ended += rows.get((agent, s)) in ("done", "failed")
    return ended, asked


# --- the committed data ------------------------------------------------------------------


def table_path(data: Path, name: str) -> Path:
    return data / "runs" / f"{name}.json.gz"


def table_current(run_dir: Path, data: Path) -> bool:
    """The run's exported table holds what its store holds now (agents and retrainings)."""
    from darlei.analysis.export import read_run_table
    from darlei.errors import RunError

    path = table_path(data, run_dir.name)
    if not path.is_file():
        return False
    try:
        table = read_run_table(path)
    except RunError:
        return False
    stored = _records(run_dir)
    return ([(r.id, r.status, r.fitness) for r in table.records]
            == [(r.id, r.status, r.fitness) for r in stored]
            and sorted((r.agent_id, r.seed, r.status) for r in table.retrains)
            == sorted((r.agent_id, r.seed, r.status) for r in _retrains(run_dir)))


def export(run_dir: Path, data: Path) -> Path:
    from darlei.analysis.export import write_run_table
    from darlei.analysis.rundata import read_run

    path = write_run_table(read_run(run_dir), table_path(data, run_dir.name))
    print(f"exported {path} ({path.stat().st_size / 1000:.0f} kB)", flush=True)
    return path


def seed_verdict(seed: int, root: Path, extra: str | None = None) -> SeedVerdict:
    """The seed's groups with their retrainings, as `darlei.analysis.verdict` holds them: the
    aging, random and initial arms, or the extra arm `extra` alone."""
    from darlei.analysis import verdict as vd
    from darlei.experiments.noise import seeds_for
    from darlei.store.db import Store

    runs = {arm: root / run_name(arm, seed) for arm in (("aging", extra) if extra else ARMS)}
    records = {arm: _records(d) for arm, d in runs.items()}
    groups = ({extra: arm_groups(records[extra])} if extra
              else verdict_groups(records["aging"], records["random"]))
    aging_by_id = {r.id: r for r in records["aging"]}
    done: dict[str, dict[tuple[str, int], float]] = {}
    run_seed = {}
    for d in runs.values():
        with Store.open(d, readonly=True) as store:
            run_seed[d.name] = store.config().seed
        done[d.name] = {(r.agent_id, r.seed): float(r.fitness) for r in _retrains(d)
                        if r.status == "done" and r.fitness is not None}
    arms = {}
    for arm, by_group in groups.items():
        source = records["aging" if arm == "initial" else arm]
        out = {}
        for group, chosen in by_group.items():
            bodies = []
            for r in chosen:
                home, key = home_of(arm, r, aging_by_id, seed)
                got = [(s, done[home][(r.id, s)]) for s in seeds_for(run_seed[home], r.id,
                                                                     VERDICT_SEEDS)
                       if (r.id, s) in done[home]]
                bodies.append(vd.Body(r.id, key, r.generation, float(r.fitness),
                                      tuple(s for s, _ in got), tuple(f for _, f in got), home))
            out[group] = vd.Group(tuple(bodies))
        name = run_name("aging" if arm == "initial" else arm, seed)
        arms[arm] = vd.Arm(name, out, agents=len(source) if arm != "initial" else
                           sum(r.generation == 0 for r in source),
                           env_steps=sum(r.env_steps or 0 for r in source
                                         if arm != "initial" or r.generation == 0))
    return vd.SeedVerdict(seed, arms)


def verdict_path(data: Path) -> Path:
    return data / "verdict.json"


def verdict_has(seed: int, data: Path, root: Path, preset: str, extra: str | None = None
                ) -> bool:
    """verdict.json holds this seed's arms (or the extra arm `extra`) as the stores give them
    now."""
    from darlei.analysis import verdict as vd
    from darlei.errors import RunError

    path = verdict_path(data)
    if not path.is_file():
        return False
    try:
        v = vd.load(path)
    except RunError:
        return False
    if v.preset != preset or seed not in v.seeds:
        return False
    now = seed_verdict(seed, root, extra).arms
    return {a: v.seeds[seed].arms.get(a) for a in now} == now


# --- the items ---------------------------------------------------------------------------


def brain_data(settings: Settings, seed: int, arm: str = "brain") -> Path:
    """Where the brain experiment of `seed` (of the brain arm `arm`) writes its committed
    figures."""
    return settings.data.parent / "brain" / f"exp_{arm}-s{seed}.json"


def brain_results(settings: Settings, seed: int, arm: str = "brain") -> Path:
    """Its resumable per-training file (under the runs: not committed)."""
    return settings.runs / f"exp_{arm}-s{seed}.json"


def runs_needed(item: Item) -> list[str]:
    """The arms whose finished runs a retraining item needs (and whose tables it exports)."""
    if item.kind == "parents":
        return ["aging"]
    if item.kind == "judge":
        return ["aging", item.arm]
    return list(ARMS)


def state(item: Item, settings: Settings) -> str:
    root = settings.runs
    if item.kind == "evolve":
        return evolution_state(item.run_dir(root))
    if item.kind == "brain":
        waiting = [a for a in ("aging", item.arm)
                   if evolution_state(item.run_dir(root, a)) != "finished"]
        if waiting:
            return "waiting for " + ", ".join(f"evolve {a} seed {item.seed}" for a in waiting)
        done = brain_data(settings, item.seed, item.arm).is_file()
        return "finished" if done else "new or partial"
    needs = runs_needed(item)
    waiting = [a for a in needs if evolution_state(item.run_dir(root, a)) != "finished"]
    if waiting:
        return "waiting for " + ", ".join(f"evolve {a} seed {item.seed}" for a in waiting)
    try:
        ended, asked = trainings(retraining_of(item, root), root)
    except Exception as e:  # noqa: BLE001 - the plan shows any state, a broken one too
        return f"unreadable ({type(e).__name__}: {e})"
    if ended < asked:
        return f"{'new' if ended == 0 else 'partial'} ({ended} of {asked} retrainings)"
    exported = all(table_current(item.run_dir(root, a), settings.data) for a in needs)
    if item.kind in ("verdict", "judge"):
        extra = item.arm if item.kind == "judge" else None
        exported = exported and verdict_has(item.seed, settings.data, root, settings.preset,
                                            extra)
    return "finished" if exported else f"to export ({asked} retrainings ended)"


def do(item: Item, settings: Settings) -> None:
    root = settings.runs
    if item.kind == "brain":
        script = str(Path(__file__).resolve().parent / "exp_brain.py")
        results = str(brain_results(settings, item.seed, item.arm))
        for command in ([sys.executable, script, "retrain", "--brain",
                         str(item.run_dir(root)), "--independent",
                         str(item.run_dir(root, "aging")), "--workers", str(settings.workers),
                         "--json", results],
                        [sys.executable, script, "report", "--json", results, "--data",
                         str(brain_data(settings, item.seed, item.arm))]):
            print(" ".join(command), flush=True)
            if subprocess.call(command) != 0:
                raise SystemExit(f"{item.name}: {' '.join(command[1:3])} failed")
        return
    if item.kind == "evolve":
        run_dir = item.run_dir(root)
        arm = {**ARMS, **BRAIN_ARMS, **EXTRA_ARMS}[item.arm]
        command = [sys.executable, "-m", "darlei", "evolve", "--run-dir", str(run_dir),
                   "--preset", settings.preset, "--seed", str(item.seed), *arm,
                   *(a for kv in settings.sets for a in ("--set", kv))]
        if evolution_state(run_dir) != "new":
            command.append("--resume")
        print(" ".join(command), flush=True)
        code = subprocess.call(command)
        if code != 0:
            raise SystemExit(f"{item.name}: darlei evolve exited with {code}")
        export(run_dir, settings.data)
        return
    if state(item, settings).startswith("waiting"):
        raise SystemExit(f"{item.name}: {state(item, settings)}")
    retrain(item, settings)
    for arm in runs_needed(item):
        export(item.run_dir(root, arm), settings.data)
    if item.kind in ("verdict", "judge"):
        from darlei.analysis import verdict as vd

        path = verdict_path(settings.data)
        old = vd.load(path) if path.is_file() else None
        extra = item.arm if item.kind == "judge" else None
        v = vd.with_seed(old, seed_verdict(item.seed, root, extra), preset=settings.preset,
                         best=BEST, seeds_per_body=VERDICT_SEEDS)
        vd.save(v, path)
        print(f"wrote seed {item.seed} into {path}", flush=True)
        print(vd.per_seed_table(v), flush=True)


def retrain(item: Item, settings: Settings) -> None:
    """Retrain the item's bodies, store by store (resumable: measure skips what is done)."""
    from darlei.experiments.noise import measure

    plan = retraining_of(item, settings.runs)
    for name, ids in plan.per_run.items():
        if not ids:
            continue
        print(f"{item.name}: {len(ids)} bodies x {plan.seeds} seeds in {name}", flush=True)
        measure(settings.runs / name, ",".join(ids), plan.seeds, workers=settings.workers,
                on_event=lambda line: print(f"  {line}", flush=True))


def signal_queue(root: Path, command: str) -> None:
    """SIGSTOP or SIGCONT the loop's process group (the loop, the engine and its workers)."""
    try:
        pgid = int((root / "queue.pgid").read_text())
        os.killpg(pgid, signal.SIGSTOP if command == "pause" else signal.SIGCONT)
    except (OSError, ValueError) as e:
        raise SystemExit(f"{command}: no queue to signal under {root} ({e})") from None
    print(f"queue {'paused' if command == 'pause' else 'resumed'} (process group {pgid})")


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split(",") if x.strip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["plan", "next", "loop", "pause", "resume"])
    parser.add_argument("--runs", type=Path, default=RUNS, help="where the runs live")
    parser.add_argument("--data", type=Path, default=DATA, help="where the committed data go")
    parser.add_argument("--preset", default="population", help="the evolutions' preset")
    parser.add_argument("--seeds", type=_ints, default=SEEDS, help="seeds, in queue order")
    parser.add_argument("--parents", type=_ints, default=PARENTS,
                        help="seeds whose aging run's parents are retrained")
    parser.add_argument("--brains", type=_ints, default=BRAIN_SEEDS,
                        help="seeds of the population-brain arm (empty: none)")
    parser.add_argument("--fresh", type=_ints, default=FRESH_SEEDS,
                        help="seeds of the brain arm with fresh exploration (empty: none)")
    parser.add_argument("--sharing", type=_ints, default=SHARING_SEEDS,
                        help="seeds of the fitness-sharing arm (empty: none)")
    parser.add_argument("--workers", type=int, default=WORKERS, help="retraining workers")
    parser.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                        help="a config override of every evolution (repeatable)")
    args = parser.parse_args()
    settings = Settings(args.runs, args.data, args.preset, args.seeds, args.parents,
                        args.brains, args.workers, tuple(args.sets), args.fresh,
                        args.sharing)
    items = queue(settings)
    if args.command == "plan":
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `plan | head` ends quietly
        for item in items:
            print(f"{item.name:<32} {state(item, settings)}")
        return
    if args.command in ("pause", "resume"):
        signal_queue(args.runs, args.command)
        return
    if args.command == "loop":
        args.runs.mkdir(parents=True, exist_ok=True)
        (args.runs / "queue.pgid").write_text(f"{os.getpgid(0)}\n")
        passed = sys.argv[2:]  # the loop's own options, for every item
        while True:
            code = subprocess.call([sys.executable, __file__, "next", *passed])
            if code == 3:
                print("queue: nothing left", flush=True)
                return
            if code != 0:
                raise SystemExit(f"queue: an item failed (exit {code}); fix it and start again")
    todo = [i for i in items if state(i, settings) != "finished"]
    if not todo:
        raise SystemExit(3)
    args.runs.mkdir(parents=True, exist_ok=True)
    do(todo[0], settings)


if __name__ == "__main__":
    main()
