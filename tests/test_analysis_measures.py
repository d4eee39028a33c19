"""The report's fitness-measure agreement and noise sections, from hand-made records."""

from __future__ import annotations

import pytest

from darlei import config as cfg
from darlei.analysis import frames
from darlei.analysis.report import build_report
from darlei.analysis.rundata import read_run
from darlei.store import retrains
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from tests.results import finished, train_result


def agent(i: int, **fields: object) -> AgentRecord:
    """A done agent whose result has `fields` (fitness, forward_speed, ...)."""
    return AgentRecord(id=f"a{i}", created=i, generation=0, parent_id=None, mutation=None,
                       genome_json="{}", status="done", order=i, result=finished(**fields))


def test_rank_correlations_of_the_measures() -> None:
    recs = [agent(i, fitness=float(i), mean_reward=float(i), mean_return=float(10 - i),
                  forward_speed=float(i % 2)) for i in range(5)]
    names, matrix, n = frames.measure_agreement(recs)
    assert n == 5 and names == ("fitness", "mean_return", "forward_speed")  # reward == fitness
    assert matrix[0][0] == pytest.approx(1.0)
    assert matrix[0][1] == pytest.approx(-1.0)  # the exact opposite ranking
    assert matrix[1][0] == matrix[0][1]
    assert frames.measure_agreement(recs[:2])[0] == ()  # too few agents to compare


def test_report_shows_the_noise_of_retrained_agents(tmp_path) -> None:
    config = cfg.preset("smoke")
    with Store.create(tmp_path, config) as store:
        store.add([AgentRecord(id=f"g{i}", created=i, generation=0, parent_id=None,
                               mutation=None, genome_json="{}", status="pending")
                   for i in range(3)])
        for i in range(3):
            store.mark_running(f"g{i}", "cpu:0")
            store.mark_done(f"g{i}", train_result(fitness=1.0 + i))
        retrains.add_pending(store, [("g2", 11), ("g2", 12), ("g1", 11)])
        retrains.record(store, "g2", 11, train_result(fitness=2.5))
        retrains.record(store, "g2", 12, train_result(fitness=3.5))
        retrains.record(store, "g1", 11, None, "worker died")
    run = read_run(tmp_path)
    assert [r.status for r in run.retrains] == ["failed", "done", "done"]
    html = build_report(run, out_dir=tmp_path / "report", thumbnails=False).read_text()
    assert "Tournament flip rate among them" in html and "a lottery gives" in html
    assert "2.500, 3.500" in html and "3.000" in html  # g2: run 3.0, retrains, mean 3.0
