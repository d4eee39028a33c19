"""Selection and aging as pure functions, against windows computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from darlei.config import EvolutionConfig
from darlei.evolution import selection
from darlei.seeding import rng
from darlei.store.records import AgentRecord
from tests.results import finished


def rec(i: int, order: int | None, fitness: float | None = None, status: str = "done"
        ) -> AgentRecord:
    return AgentRecord(id=f"a{i}", created=i, generation=0, parent_id=None, mutation=None,
                       genome_json="{}", status=status, order=order,
                       result=finished(fitness))


@pytest.mark.parametrize(("q", "p", "t", "g"), [
    (0, 10, 5, 0), (9, 10, 5, 0), (10, 10, 5, 0), (14, 10, 5, 0), (15, 10, 5, 1),
    (19, 10, 5, 1), (20, 10, 5, 2), (600, 100, 50, 10), (149, 100, 50, 0), (150, 100, 50, 1),
])
def test_generation_formula(q: int, p: int, t: int, g: int) -> None:
    assert selection.generation(q, p, t) == g


def test_generation_rejects_nonsense() -> None:
    with pytest.raises(ValueError):
        selection.generation(3, 0, 2)
    with pytest.raises(ValueError):
        selection.generation(-1, 3, 2)


def test_total_agents() -> None:
    assert selection.total_agents(EvolutionConfig(population=100, tournaments_per_generation=50,
                                                  generations=10)) == 600
    assert selection.total_agents(EvolutionConfig(population=3, tournaments_per_generation=2,
                                                  generations=0)) == 3


def test_window_slides_by_t_in_completion_order() -> None:
    # P = 4, T = 2. Created order differs from completion order on purpose.
    orders = [3, 0, 5, 1, 2, 4, 6]  # agent i finished as orders[i]
    records = [rec(i, o, fitness=float(i)) for i, o in enumerate(orders)]
    # Q = 7: G = floor((7 - 4) / 2) = 1, window = completion orders [2, 7) -> agents 4,0,5,2,6
    g, win = selection.window(records, 4, 2)
    assert g == 1
    assert [r.id for r in win] == ["a4", "a0", "a5", "a2", "a6"]
    # Q = 5 (first five by completion): G = 0, the window is all of them, oldest first
    first5 = [r for r in records if r.order < 5]
    g, win = selection.window(first5, 4, 2)
    assert g == 0
    assert [r.id for r in win] == ["a1", "a3", "a4", "a0", "a5"]


def test_window_excludes_failed_and_unfinished() -> None:
    records = [rec(0, 0, 1.0), rec(1, None, None, "failed"), rec(2, 1, 2.0),
               rec(3, None, None, "running"), rec(4, 2, 3.0, status="failed"),
               rec(5, None, None, "pending"), rec(6, 3, 0.5)]
    # Q = 4 agents ever finished (a4 finished, then was failed: it keeps its age); P=2, T=1:
    # G = 2, window = orders [2, 4) = a4 (failed, left out), a6
    g, win = selection.window(records, 2, 1)
    assert g == 2
    assert [r.id for r in win] == ["a6"]


def test_window_size_between_p_and_p_plus_t_minus_1() -> None:
    p, t = 5, 3
    for q in range(p, 40):
        records = [rec(i, i, 0.0) for i in range(q)]
        _, win = selection.window(records, p, t)
        assert p <= len(win) <= p + t - 1


def test_winner_is_fittest_and_ties_go_to_first_drawn() -> None:
    a, b, c = rec(0, 0, 1.0), rec(1, 1, 3.0), rec(2, 2, 3.0)
    assert selection.winner([a, b, c, a]).id == "a1"
    assert selection.winner([c, a, b]).id == "a2"
    nan = rec(3, 3, float("nan"))
    assert selection.winner([nan, a]).id == "a0"
    with pytest.raises(ValueError):
        selection.winner([])


def test_draw_is_uniform_with_replacement_and_seeded() -> None:
    win = [rec(i, i, float(i)) for i in range(4)]
    drawn = selection.draw(win, rng(0, "tournament", 7), 4)
    again = selection.draw(win, rng(0, "tournament", 7), 4)
    assert [r.id for r in drawn] == [r.id for r in again]
    # the same draw as the generator's own integers: uniform over window positions
    expect = rng(0, "tournament", 7).integers(0, 4, size=4)
    assert [r.id for r in drawn] == [f"a{int(i)}" for i in expect]
    counts = np.zeros(4)
    g = rng(1, "x")
    for _ in range(2000):
        for r in selection.draw(win, g, 4):
            counts[r.created] += 1
    assert counts.min() > 0.2 * counts.sum() and counts.max() < 0.3 * counts.sum()
    # with replacement: some tournament of 4 over a window of 4 repeats a participant
    assert any(len({r.id for r in selection.draw(win, g, 4)}) < 4 for _ in range(20))


def test_draw_of_an_empty_window_is_an_error() -> None:
    with pytest.raises(ValueError):
        selection.draw([], rng(0), 4)


def test_tournament_picks_winner_of_its_draw() -> None:
    win = [rec(i, i, float(-i)) for i in range(10)]  # lower index = fitter
    g1, g2 = rng(5, "tournament", 3), rng(5, "tournament", 3)
    drawn = selection.draw(win, g1, 4)
    assert selection.tournament(win, g2, 4).id == min(drawn, key=lambda r: r.created).id


def test_a_close_winner_trains_again_and_the_tournament_is_decided_on_means() -> None:
    a, b, c = rec(0, 0, 3.0), rec(1, 1, 2.9), rec(2, 2, 1.0)
    drawn = [c, b, a, b]
    # a leads b by 0.1 < 0.25: a trains again first
    assert selection.finalist(drawn, {}, set(), 0.25) == (a, True)
    # a clear lead (margin 0.05) or a single distinct participant: the paper's winner, at once
    assert selection.finalist(drawn, {}, set(), 0.05) == (a, False)
    assert selection.finalist([c, c], {}, set(), 10.0) == (c, False)
    # a's extra trainings averaged 2.7: b now wins, and is close too, so b trains again ...
    assert selection.finalist(drawn, {"a0": 2.7}, {"a0"}, 0.25) == (b, True)
    # ... and once b's are in (2.95), b wins on its mean
    assert selection.finalist(drawn, {"a0": 2.7, "a1": 2.95}, {"a0", "a1"}, 0.25) == (b, False)
    # a decided winner reproduces even when close
    assert selection.finalist(drawn, {"a0": 2.95}, {"a0"}, 0.25) == (a, False)
    # ties go to the first drawn, as in `winner`
    tie = [rec(3, 3, 2.0), rec(4, 4, 2.0)]
    assert selection.finalist(tie, {}, set(), 0.0)[0].id == "a3"


def test_finalist_seeds_need_the_aging_tournament() -> None:
    from darlei.errors import ConfigError

    assert EvolutionConfig(finalist_seeds=3).finalist_seeds == 3
    with pytest.raises(ConfigError, match="evolution.finalist_seeds must be 1 unless "
                                          "evolution.selection is aging_tournament"):
        EvolutionConfig(finalist_seeds=2, selection="novelty")
    with pytest.raises(ConfigError, match="evolution.finalist_seeds must be >= 1"):
        EvolutionConfig(finalist_seeds=0)
