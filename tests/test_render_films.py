"""Films of agents: a real checkpoint (an untrained policy, so no training is needed) drives the
real task, and the MP4 holds moving frames of the creature."""

from __future__ import annotations

import dataclasses

import imageio.v3 as iio
import numpy as np
import pytest

from darlei import config as cfg
from darlei.errors import CheckpointError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.render import RenderError, films
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.networks import ActorCritic
from darlei.tasks.locomotion import LocomotionTask
from tests.render_support import needs_gl


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    config = cfg.preset("smoke")
    genome = initial_pool(config.morphology, 1, seed=11)[0]
    xml = to_xml(genome, config.morphology)
    task = LocomotionTask(xml, dataclasses.replace(config.task, num_envs=1), seed=0)
    net = ActorCritic(task.obs_dim, task.act_dim, config.ppo)
    task.close()
    path = tmp_path_factory.mktemp("agent") / "checkpoint.pt"
    return save_checkpoint(path, net, config, xml, env_steps=0, seed=0)


@needs_gl
def test_film_of_a_checkpoint(checkpoint, tmp_path):
    out = films.film_checkpoint(checkpoint, tmp_path / "walk.mp4", seconds=1.0, fps=20,
                                width=160, height=120)
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 20 and frames.shape[1:] == (120, 160, 3)
    assert frames[0].std() > 10.0
    # the creature moves under the policy: the first and last frames differ (codec noise < 30)
    moved = np.abs(frames[0].astype(int) - frames[-1].astype(int)).max(axis=2) > 30
    assert moved.mean() > 0.002


def test_film_of_an_agent_without_checkpoint_is_a_clear_error(tmp_path):
    (tmp_path / "agents" / "x").mkdir(parents=True)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        films.film_agent(tmp_path, "x", tmp_path / "x.mp4")


def test_write_video_needs_frames(tmp_path):
    with pytest.raises(RenderError, match="no frames"):
        films.write_video(tmp_path / "v.mp4", [], fps=10)
