"""Selection strategies: hand-made populations with hand-computed niches, species and novelty;
the default is the paper's tournament bit for bit; every strategy in a real smoke evolution."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from darlei import config as cfg
from darlei.errors import ConfigError
from darlei.evolution import selection, strategies
from darlei.evolution.engine import Engine, _insert_initial, evolve
from darlei.evolution.strategies import (
    Pool,
    choose_parent,
    niche_counts,
    novelty_scores,
    ranks,
    species_of_window,
)
from darlei.execution.executors import LocalExecutor
from darlei.morphology.genome import Genome, Hinge, Limb
from darlei.morphology.species import assign_species
from darlei.registry import SELECTIONS as REGISTERED
from darlei.seeding import rng
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from tests.kill_support import kill_after, resume_command, tiny_evolve
from tests.results import finished, train_result
from tests.test_evolution_engine import check_run, lineage_key, tiny

SELECTIONS = REGISTERED.names()


def _limb(limb_id: int, parent: int | None = None, length: float = 0.2) -> Limb:
    return Limb(limb_id, parent, "torso" if parent is None else "end", 0, 180, length,
                (Hinge("x", (-30, 30), 150.0),))


def _genome(name: str, limbs: list[Limb]) -> Genome:
    return Genome(name, None, None, 0.1, 500.0, 0.05, 500.0, tuple(limbs),
                  max(limb.id for limb in limbs) + 1)


# g0 -- g1: 0.125 (longer limb 0), g0 -- g2: 1 (one more limb), g1 -- g2: 1.125,
# g3 has four more limbs than g0 (the first one as g2's): g0 -- g3: 4, g1 -- g3: 4.125, g2 -- g3: 3
G = [
    _genome("g0", [_limb(0)]),
    _genome("g1", [_limb(0, length=0.3)]),
    _genome("g2", [_limb(0), _limb(1, 0)]),
    _genome("g3", [_limb(0)] + [_limb(i, 0) for i in range(1, 5)]),
]


def _records(fitness: list[float], genomes: list[Genome] = G,
             behaviour: list[str | None] | None = None) -> tuple[AgentRecord, ...]:
    return tuple(AgentRecord(id=g.id, created=i, generation=0, parent_id=None, mutation=None,
                             genome_json=g.to_json(), status="done", order=i,
                             result=finished(f, behaviour=None if behaviour is None
                                             else behaviour[i]))
                 for i, (g, f) in enumerate(zip(genomes, fitness, strict=True)))


KNOBS = {"radius": "fitness_sharing", "threshold": "speciation", "min_size": "speciation",
         "weight": "novelty", "k": "novelty"}
"""A strategy knob -> the strategy whose config holds it."""


def _ev(base: cfg.EvolutionConfig | None = None, **fields: object) -> cfg.EvolutionConfig:
    """`base` (default EvolutionConfig()) with `fields` set, a strategy's knobs by their own
    names (`radius=2.0`), as `evolution.<strategy>.<knob>` would set them."""
    data: dict[str, object] = {}
    for key, value in fields.items():
        if key in KNOBS:
            data.setdefault(KNOBS[key], {})[key] = value  # type: ignore[index]
        else:
            data[key] = value
    return cfg.merge(base or cfg.EvolutionConfig(), data, "evolution.")


def test_hand_made_niche_counts() -> None:
    # radius 2: sh(d) = 1 - d / 2 below 2, so g3 shares with nobody
    m = niche_counts(G, 2.0)
    assert m == pytest.approx([1 + (1 - 0.125 / 2) + 0.5, (1 - 0.125 / 2) + 1 + (1 - 1.125 / 2),
                               0.5 + (1 - 1.125 / 2) + 1, 1.0])
    assert niche_counts(G, 2.0, among=[3, 0]) == pytest.approx([m[3], m[0]])
    assert niche_counts(G, 0.1) == [1.0, 1.0, 1.0, 1.0]  # everyone alone


def test_hand_made_species() -> None:
    assert assign_species(G, 1.5) == [0, 0, 0, 1]
    assert assign_species(G, 0.5) == [0, 0, 1, 2]
    assert assign_species(G, 10.0) == [0, 0, 0, 0]
    recs = _records([1.0, 2.0, 3.0, 4.0])
    # founders persist: g0 aged out of the window still holds g1 and g2 together at 1.05
    assert species_of_window(Pool(recs[1:], recs[:1]), 1.05) == [[0, 1], [2]]
    assert species_of_window(Pool(recs[1:]), 1.05) == [[0], [1], [2]]


def test_fitness_sharing_picks_by_shared_fitness_with_negative_fitness() -> None:
    recs = _records([-5.0, -4.0, -3.0, -2.9])
    ev = _ev(selection="fitness_sharing", radius=2.0, participants=3)
    m = niche_counts(G, 2.0)
    shifted = [0.0, 1.0, 2.0, 2.1]  # f - min(f): crowding can only lower a score
    score = [s / n for s, n in zip(shifted, m, strict=True)]
    assert score[1] < score[2] < score[3]
    for k in range(50):
        drawn = [int(i) for i in rng(7, "tournament", k).integers(0, 4, size=3)]
        want = max(drawn, key=lambda i: (score[i], -drawn.index(i)))
        got = choose_parent(Pool(recs), rng(7, "tournament", k), ev)
        assert got.id == recs[want].id


def test_speciation_draws_species_by_mean_shifted_fitness() -> None:
    recs = _records([1.0, 2.0, 3.0, 10.0])  # species {g0, g1, g2} and {g3} at 1.5
    ev = _ev(selection="speciation", threshold=1.5, min_size=2)
    picks = [choose_parent(Pool(recs), rng(1, "tournament", k), ev).id for k in range(300)]
    assert "g3" not in picks  # its species is below the minimum size
    ev1 = _ev(ev, min_size=1)
    picks = [choose_parent(Pool(recs), rng(1, "tournament", k), ev1).id for k in range(2000)]
    # shifted fitness [0, 1, 2, 9]: species means 1 and 9, so g3's species 9 times in 10
    assert picks.count("g3") / len(picks) == pytest.approx(0.9, abs=0.03)
    # no eligible species: all of them are
    ev9 = _ev(ev, min_size=9)
    assert {choose_parent(Pool(recs), rng(1, "tournament", k), ev9).id
            for k in range(100)} >= {"g3"}


def _desc(displacement: float) -> str:
    return json.dumps([0.5] * 10 + [displacement])


def test_novelty_hand_computed() -> None:
    assert ranks([3.0, 1.0, 2.0, 2.0]) == [1.0, 0.0, 0.5, 0.5]
    assert ranks([5.0]) == [0.0]
    d = [(0.5,) * 10 + (x,) for x in (0.0, 1.0, 2.0, 10.0)]
    std = float(np.std([0.0, 1.0, 2.0, 10.0]))
    assert novelty_scores(d, [], 1) == pytest.approx([1 / std, 1 / std, 1 / std, 8 / std])
    assert novelty_scores(d, [], 2) == pytest.approx([1.5 / std, 1 / std, 1.5 / std,
                                                      8.5 / std])
    # the archive counts as neighbours; a missing descriptor is the least novel
    arch = [(0.5,) * 10 + (10.0,)]
    nov = novelty_scores([d[0], None, d[3]], arch, 1)
    assert nov[1] == float("-inf") and nov[2] == 0.0 and nov[0] > 0


def test_novelty_weight_moves_the_choice_from_fitness_to_novelty() -> None:
    recs = _records([4.0, 3.0, 2.0, 1.0],
                    behaviour=[_desc(0.0), _desc(0.1), _desc(0.2), _desc(9.0)])
    pure = _ev(selection="novelty", weight=1.0, participants=4, k=1)
    none = _ev(pure, weight=0.0)
    tourn = _ev(participants=4)
    for k in range(40):
        r = choose_parent(Pool(recs), rng(3, "tournament", k), pure)
        drawn = selection.draw(recs, rng(3, "tournament", k), 4)
        assert r.id == ("g3" if any(x.id == "g3" for x in drawn) else r.id)
        # w = 0 ranks by fitness alone: the paper's tournament winner
        assert choose_parent(Pool(recs), rng(3, "tournament", k), none).id == \
            selection.tournament(recs, rng(3, "tournament", k), 4).id
        assert choose_parent(Pool(recs), rng(3, "tournament", k), tourn).id == \
            selection.tournament(recs, rng(3, "tournament", k), 4).id


def test_aging_tournament_is_the_papers_bit_for_bit() -> None:
    recs = _records([0.5, 2.0, -1.0, 2.0])
    ev = _ev()
    assert ev.selection == "aging_tournament"
    for k in range(200):
        a = rng(5, "tournament", k)
        b = rng(5, "tournament", k)
        assert choose_parent(Pool(recs), a, ev) is selection.tournament(recs, b, ev.participants)
        assert a.random() == b.random()  # the same draws consumed


def test_strategies_cover_the_config_and_config_checks() -> None:
    assert SELECTIONS == ("aging_tournament", "fitness_sharing", "speciation", "novelty",
                          "random_search")
    with pytest.raises(ConfigError, match="evolution.inherit"):
        _ev(selection="random_search", inherit="parent")
    with pytest.raises(ValueError, match="without parents"):
        choose_parent(Pool(_records([1.0, 2.0, 3.0, 4.0])), rng(0, "tournament", 0),
                      _ev(selection="random_search"))
    with pytest.raises(ConfigError, match="evolution.selection"):
        _ev(selection="nsga")
    with pytest.raises(ConfigError, match="evolution.novelty.weight"):
        _ev(selection="novelty", weight=1.5)
    with pytest.raises(ConfigError, match="evolution.fitness_sharing.radius"):
        _ev(selection="fitness_sharing", radius=0.0)
    with pytest.raises(ConfigError, match="evolution.novelty: knobs of the selection strategy"):
        _ev(selection="speciation", weight=0.5)


@pytest.mark.parametrize("name", SELECTIONS)
def test_engine_children_are_pure_functions_of_the_records(tmp_path: Path, name: str) -> None:
    """Two stores with the same records make the same children (what resume relies on); an
    unreadable window genome fails that agent and selection goes on."""
    knob = ["evolution.fitness_sharing.radius=2.0"] if name == "fitness_sharing" else []
    config = tiny(4, f"evolution.selection={name}", *knob,
                  population=4, per_gen=2, gens=2)
    made = []
    for run in ("a", "b"):
        with Store.create(tmp_path / run, config) as store:
            _insert_initial(store, config)
            engine = Engine(tmp_path / run, config, store, LocalExecutor(1))
            for i, r in enumerate(store.agents()):
                store.mark_running(r.id, "cpu:0")
                store.mark_done(r.id, train_result(fitness=float(i) - 2.0,
                                                   behaviour=_desc(float(i))))
            kids = [engine._make_child(), engine._make_child()]
            made.append([(c.parent_id, c.genome_json) for c in kids if c is not None])
    assert made[0] == made[1] and len(made[0]) == 2


def test_unreadable_window_genome_is_failed(tmp_path: Path) -> None:
    import sqlite3

    config = tiny(4, "evolution.selection=fitness_sharing", population=3, per_gen=2, gens=1)
    with Store.create(tmp_path, config) as store:
        _insert_initial(store, config)
        engine = Engine(tmp_path, config, store, LocalExecutor(1))
        ids = [r.id for r in store.agents()]
        for r in ids:
            store.mark_running(r, "cpu:0")
            store.mark_done(r, train_result(fitness=1.0))
        conn = sqlite3.connect(tmp_path / "population.sqlite")
        with conn:
            conn.execute("UPDATE agents SET genome_json = '[' WHERE id = ?", (ids[0],))
        conn.close()
        child = engine._make_child()
        assert child is not None and child.parent_id in ids[1:]
        assert store.agent(ids[0]).status == "failed"


def test_random_search_children_are_valid_fresh_bodies_of_their_own_stream() -> None:
    from darlei.morphology.genome import canonical_form
    from darlei.morphology.sample import grow_random
    from darlei.morphology.validate import validate

    morph = cfg.preset("smoke").morphology
    kids = [strategies.random_search(morph, 7, k, f"c{k:05d}") for k in range(3, 9)]
    again = [strategies.random_search(morph, 7, k, f"c{k:05d}") for k in range(3, 9)]
    assert [g.to_json() for g in kids] == [g.to_json() for g in again]
    assert len({canonical_form(g) for g in kids}) > 1  # not one body over and over
    for k, g in zip(range(3, 9), kids, strict=True):
        validate(g, morph)
        assert (g.id, g.parent_id, g.mutation) == (f"c{k:05d}", None, "random")
        # a key of its own: not the initial candidate of the same index, nor another seed's
        assert not g.body_equal(grow_random(morph, rng(7, "candidate", k), "x"))
    assert strategies.random_search(morph, 8, 3, "c00003").to_json() != kids[0].to_json()


def test_engine_makes_random_search_children_without_parents(tmp_path: Path) -> None:
    config = tiny(4, "evolution.selection=random_search", population=3, per_gen=2, gens=2)
    with Store.create(tmp_path, config) as store:
        _insert_initial(store, config)
        engine = Engine(tmp_path, config, store, LocalExecutor(1))
        for i, r in enumerate(store.agents()):
            store.mark_running(r.id, "cpu:0")
            store.mark_done(r.id, train_result(fitness=float(i)))
        child = engine._make_child()
        assert child is not None
        assert (child.created, child.generation, child.parent_id, child.mutation) \
            == (3, 1, None, "random")
        expected = strategies.random_search(config.morphology, 4, 3, child.id)
        assert child.genome_json == expected.to_json()
        assert store.agent(child.id).status == "pending"


# -- real evolutions (slow) -------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", [s for s in SELECTIONS if s != "aging_tournament"])
def test_smoke_evolution_with_each_strategy(tmp_path: Path, name: str) -> None:
    run = tmp_path / "run"
    snap = evolve(run, tiny(2, f"evolution.selection={name}", population=3, per_gen=2, gens=1))
    assert (snap.done, snap.failed) == (5, 0)
    records = check_run(run)
    for r in records:  # every trained agent stored its behaviour descriptor
        values = json.loads(r.measured("behaviour"))
        assert len(values) == 11 and all(0.0 <= v <= 1.0 for v in values[:10])


@pytest.mark.slow
def test_random_search_is_deterministic_resumes_after_sigkill_and_analyses(
        tmp_path: Path) -> None:
    """One worker, the same seed: the same genomes and fitness twice, and after a SIGKILL and a
    resume; the analysis reads a run whose children have no parents."""
    from darlei.analysis import frames
    from darlei.cli import main

    new = tiny_evolve(6, "evolution.selection=random_search", generations=2)
    runs = []
    for name in ("ref", "again"):
        runs.append(tmp_path / name)
        subprocess.run([*new, "--run-dir", str(runs[-1])], check=True, capture_output=True,
                       timeout=600)
    expected = lineage_key(check_run(runs[0]))
    assert lineage_key(check_run(runs[1])) == expected
    run = tmp_path / "run"
    counts = kill_after([*new, "--run-dir", str(run)], run, 4)
    assert 0 < counts["done"] < len(expected)
    subprocess.run(resume_command(run), check=True, capture_output=True, timeout=600)
    records = check_run(run)
    assert lineage_key(records) == expected
    kids = [r for r in records if r.generation > 0]
    assert len(kids) == 4 and all(r.parent_id is None for r in kids)
    assert all(frames.mutation_cycles(records)[r.id] == 0 for r in kids)  # their own ancestor
    assert all(frames.improvements(records)[r.id] == 0.0 for r in kids)
    assert main(["report", str(run), "--no-thumbnails", "--out", str(tmp_path / "rep")]) == 0
    assert "random" in (tmp_path / "rep" / "index.html").read_text()


@pytest.mark.slow
def test_novelty_evolution_resumes_after_sigkill_with_the_same_decisions(tmp_path: Path) -> None:
    new = tiny_evolve(5, "evolution.selection=novelty", generations=2)
    ref = tmp_path / "ref"
    subprocess.run([*new, "--run-dir", str(ref)], check=True, capture_output=True, timeout=600)
    expected = lineage_key(check_run(ref))
    run = tmp_path / "run"
    counts = kill_after([*new, "--run-dir", str(run)], run, 4)
    assert 0 < counts["done"] < len(expected)
    subprocess.run(resume_command(run), check=True, capture_output=True, timeout=600)
    assert lineage_key(check_run(run)) == expected
