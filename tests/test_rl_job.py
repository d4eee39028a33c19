"""The typed front door: TrainJob and TrainResult survive to_dict/from_dict and pickling, and a
job from a genome trains the same creature as a job from its MJCF."""

from __future__ import annotations

import json
import math
import pickle

import pytest

from darlei import config as cfg
from darlei.errors import ConfigError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.rl.job import TrainJob
from darlei.rl.result import TrainResult
from tests.results import train_result


def test_job_round_trips_as_plain_data_and_pickle() -> None:
    c = cfg.override(cfg.preset("smoke"), ["task.num_envs=16"])
    genome = initial_pool(c.morphology, 1, seed=3)[0]
    job = TrainJob(config=c, seed=7, genome_json=genome.to_json(), name=genome.id,
                   device="cpu", out_dir="/tmp/x")
    data = json.loads(json.dumps(job.to_dict()))
    assert TrainJob.from_dict(data) == job
    assert pickle.loads(pickle.dumps(job)) == job
    assert job.model_xml() == to_xml(genome, c.morphology)
    assert TrainJob(config=c, seed=1, xml="<mujoco/>").model_xml() == "<mujoco/>"


def test_job_needs_exactly_one_model() -> None:
    c = cfg.preset("smoke")
    with pytest.raises(ConfigError, match="exactly one"):
        TrainJob(config=c, seed=0)
    with pytest.raises(ConfigError, match="exactly one"):
        TrainJob(config=c, seed=0, xml="<mujoco/>", genome_json="{}")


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
