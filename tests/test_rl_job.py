"""The typed front door: TrainJob and TrainResult survive to_dict/from_dict and pickling, and a
job has one seed, the run's terrain seed resolved into its task."""

from __future__ import annotations

import json
import math
import pickle

import pytest

from darlei import config as cfg
from darlei.contracts.job import TrainJob, make_job
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError
from darlei.morphology.mjcf import genome_xml, to_xml
from darlei.morphology.sample import initial_pool
from tests.results import train_result


def test_job_round_trips_as_plain_data_and_pickle() -> None:
    c = cfg.override(cfg.preset("smoke"), ["task.num_envs=16", "seed=5"])
    genome = initial_pool(c.morphology, 1, seed=3)[0]
    xml = genome_xml(genome.to_json(), c.morphology)
    assert xml == to_xml(genome, c.morphology)
    job = make_job(c, 7, xml, name=genome.id, device="cpu", out_dir="/tmp/x")
    data = json.loads(json.dumps(job.to_dict()))
    assert TrainJob.from_dict(data) == job
    assert pickle.loads(pickle.dumps(job)) == job
    assert job.seed == job.config.seed == 7 and job.config.task.world_options is None
    variable = cfg.override(c, ["task.world=variable"])
    assert make_job(variable, 7, xml).config.task.world_options.terrain_seed == 5
    explicit = cfg.override(c, ["task.world=variable", "task.variable.terrain_seed=2"])
    assert make_job(explicit, 7, xml).config.task.world_options.terrain_seed == 2


def test_job_needs_a_model_and_an_explicit_terrain_seed() -> None:
    c = cfg.preset("smoke")
    with pytest.raises(ConfigError, match="MJCF"):
        make_job(c, 0, "")
    with pytest.raises(ConfigError, match="terrain_seed"):
        TrainJob(config=cfg.override(c, ["task.world=variable"]), xml="<mujoco/>")


def test_result_round_trips_nan_as_none() -> None:
    r = train_result(mean_return=math.nan, curve=({"env_steps": 8.0, "kl": math.nan},),
                     checkpoint="/a/checkpoint.pt")
    data = json.loads(json.dumps(r.to_dict()))  # strict JSON: NaN went to null
    assert data["mean_return"] is None and data["curve"][0]["kl"] is None
    back = TrainResult.from_dict(data)
    assert math.isnan(back.mean_return) and math.isnan(back.curve[0]["kl"])
    assert back.fitness == r.fitness and back.checkpoint == r.checkpoint
    assert math.isnan(back.eval_speed)
    with pytest.raises(Exception, match="unknown fields"):
        TrainResult.from_dict({**data, "bogus": 1})
