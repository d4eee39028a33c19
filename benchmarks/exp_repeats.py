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
committed data by the analysis items.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

RUNS = Path("runs/repeats")
SEEDS = (1, 2, 3, 4, 0)
"""Seed 0's runs of the earlier sittings were lost with their machine: it runs again, last."""

ARMS = {
    "aging": (),
    "random": ("--set", "evolution.selection=random_search"),
}


@dataclass(frozen=True)
class Item:
    """One unit of the queue: what to do, and how to tell it is done."""

    name: str
    kind: str  # "evolve"
    arm: str
    seed: int

    def run_dir(self, root: Path) -> Path:
        return root / f"{self.arm}-s{self.seed}"


def queue() -> list[Item]:
    """The items in order: per seed the two arms' evolutions (so paired verdicts accumulate)."""
    items = []
    for seed in SEEDS:
        for arm in ARMS:
            items.append(Item(f"evolve {arm} seed {seed}", "evolve", arm, seed))
    return items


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


def state(item: Item, root: Path) -> str:
    return evolution_state(item.run_dir(root))


def do(item: Item, root: Path) -> None:
    run_dir = item.run_dir(root)
    command = [sys.executable, "-m", "darlei", "evolve", "--run-dir", str(run_dir),
               "--preset", "population", "--seed", str(item.seed), *ARMS[item.arm]]
    if state(item, root) != "new":
        command.append("--resume")
    print(" ".join(command), flush=True)
    code = subprocess.call(command)
    if code != 0:
        raise SystemExit(f"{item.name}: darlei evolve exited with {code}")


def signal_queue(root: Path, command: str) -> None:
    """SIGSTOP or SIGCONT the loop's process group (the loop, the engine and its workers)."""
    try:
        pgid = int((root / "queue.pgid").read_text())
        os.killpg(pgid, signal.SIGSTOP if command == "pause" else signal.SIGCONT)
    except (OSError, ValueError) as e:
        raise SystemExit(f"{command}: no queue to signal under {root} ({e})") from None
    print(f"queue {'paused' if command == 'pause' else 'resumed'} (process group {pgid})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["plan", "next", "loop", "pause", "resume"])
    parser.add_argument("--runs", type=Path, default=RUNS, help="where the runs live")
    args = parser.parse_args()
    items = queue()
    if args.command == "plan":
        for item in items:
            print(f"{item.name:<32} {state(item, args.runs)}")
        return
    if args.command in ("pause", "resume"):
        signal_queue(args.runs, args.command)
        return
    if args.command == "loop":
        args.runs.mkdir(parents=True, exist_ok=True)
        (args.runs / "queue.pgid").write_text(f"{os.getpgid(0)}\n")
        while True:
            code = subprocess.call([sys.executable, __file__, "next", "--runs", str(args.runs)])
            if code == 3:
                print("queue: nothing left", flush=True)
                return
            if code != 0:
                raise SystemExit(f"queue: an item failed (exit {code}); fix it and start again")
    todo = [i for i in items if state(i, args.runs) != "finished"]
    if not todo:
        raise SystemExit(3)
    args.runs.mkdir(parents=True, exist_ok=True)
    do(todo[0], args.runs)


if __name__ == "__main__":
    main()
