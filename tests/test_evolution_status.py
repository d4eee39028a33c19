"""`darlei status`'s lines say what they count: unborn children in the total, what each time is,
and that `gen` is the aging window's generation, not the mutation depth."""

from __future__ import annotations

from darlei import config as cfg
from darlei.cli.evolve import _print_summary
from darlei.evolution.status import summarize_records
from darlei.store.records import AgentRecord
from tests.analysis_population import population

SMOKE = cfg.preset("smoke")


def printed(capsys, summary) -> str:
    _print_summary({"run_dir": "runs/r", "seed": 0, "held_by": "darlei evolve (pid 1)",
                    "hardware": [], "nodes": [], "slots_now": 2, **summary})
    return " ".join(capsys.readouterr().out.split())


def test_the_counts_add_up_to_the_total_with_the_children_not_made_yet(capsys):
    initial = [AgentRecord(id=f"g{i}", created=i, generation=0, parent_id=None, mutation=None,
                           genome_json="", status="running" if i < 2 else "pending")
               for i in range(4)]
    counts = {"pending": 2, "running": 2, "done": 0, "failed": 0}
    summary = summarize_records(initial, counts, SMOKE.evolution, created_at=0.0)
    assert summary["total"] == 8 and summary["unborn"] == 4
    out = printed(capsys, summary)
    assert ("0 done, 0 failed, 2 running, 2 pending, 4 children not made yet of 8 agents"
            in out)
    assert "2 training slots now (trainings the engine's executor runs at once)" in out


def test_each_time_says_what_it_is_and_gen_is_the_windows(capsys):
    records = population()
    counts = {"pending": 0, "running": 0, "done": 8, "failed": 1}
    summary = summarize_records(records, counts, SMOKE.evolution, created_at=1000.0)
    g = next(b for b in summary["best"] if b["id"] == "g")
    assert (g["generation"], g["mutations"], g["lineage"]) == (2, 2, ["g", "d", "a"])
    out = printed(capsys, summary)
    assert "training: " in out and " s per agent (one agent's training, mean)" in out
    assert "min per finished agent per worker (the run's wall clock x 2 workers / agents " \
           "finished: trainings and everything between them)" in out
    assert "an agent's is the window's when it was made, not its number of mutations" in out
    assert "window gen" in out and "mutations" in out and "unborn" not in out


def test_the_eta_counts_the_slots_that_wait_for_the_initial_population():
    from darlei.evolution.engine import Snapshot

    def snap(finished, in_flight, slots):
        return Snapshot(total=25, created=10, done=finished, failed=0, running=len(in_flight),
                        pending=0, generation=0, best_id=None, best_fitness=None,
                        elapsed_s=60.0, steps_total=25_000_000,
                        steps_settled=finished * 1_000_000, in_flight=in_flight,
                        steps_per_s=1000.0 * len(in_flight), slots=slots)

    last_initial = (("g0009", 500_000),)  # one of 2 slots busy: children wait for it
    assert snap(9, last_initial, 0).eta_s == 15_500_000 / 1000  # slots unknown: as measured
    assert snap(9, last_initial, 2).eta_s == 15_500_000 / 2000  # the rest runs on both
    assert snap(24, (("c00024", 500_000),), 2).eta_s == 500_000 / 1000  # the last one alone
    both = (("c00011", 0), ("c00012", 0))
    assert snap(10, both, 2).eta_s == 15_000_000 / 2000
