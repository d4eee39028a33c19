"""A run's exported table (darlei.analysis.export) gives back what the store holds."""

from __future__ import annotations

import gzip
import json

import pytest

from darlei.analysis import frames, mutations
from darlei.analysis.export import read_run_table, write_run_table
from darlei.analysis.rundata import read_run
from darlei.errors import RunError
from darlei.store import retrains
from darlei.store.db import Store
from tests.analysis_population import write_run
from tests.results import train_result


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    run = write_run(tmp_path_factory.mktemp("run"))
    with Store.open(run) as store:  # one retraining done, one failed, one still pending
        retrains.add_pending(store, [("g", 11), ("g", 12), ("d", 13)])
        retrains.record(store, "g", 11, train_result(fitness=28.5))
        retrains.record(store, "g", 12, None, "simulation unstable")
    return run


def test_the_table_holds_every_agent_and_retraining(run_dir, tmp_path):
    run = read_run(run_dir)
    path = write_run_table(run, tmp_path / "runs" / "x.json.gz")
    table = read_run_table(path)
    assert table.name == run_dir.name and table.config == run.config
    assert table.retrains == run.retrains and len(table.retrains) == 3
    assert len(table.records) == len(run.records) == 10
    for got, stored in zip(table.records, run.records, strict=True):
        assert (got.id, got.created, got.generation, got.parent_id, got.mutation, got.status,
                got.order, got.failure, got.created_at, got.finished_at) \
            == (stored.id, stored.created, stored.generation, stored.parent_id, stored.mutation,
                stored.status, stored.order, stored.failure, stored.created_at,
                stored.finished_at)
        assert got.fitness == stored.fitness and got.env_steps == stored.env_steps
        if stored.genome_json:
            assert json.loads(got.genome_json) == json.loads(stored.genome_json)
    # every table of the analysis is the same on the exported records
    assert frames.generation_stats(table.records) == frames.generation_stats(run.records)
    assert mutations.analyse(table.records, table.retrains, table.config) \
        == mutations.analyse(run.records, run.retrains, run.config)


def test_the_same_run_writes_the_same_bytes(run_dir, tmp_path):
    run = read_run(run_dir)
    a = write_run_table(run, tmp_path / "a.json.gz").read_bytes()
    b = write_run_table(run, tmp_path / "b.json.gz").read_bytes()
    assert a == b and len(a) < 20_000


def test_a_file_that_is_not_a_table_is_refused(tmp_path):
    (tmp_path / "plain.json.gz").write_bytes(gzip.compress(b'{"format": "other"}'))
    (tmp_path / "broken.json.gz").write_bytes(b"not gzip")
    for name in ("plain.json.gz", "broken.json.gz"):
        with pytest.raises(RunError, match="run table"):
            read_run_table(tmp_path / name)
