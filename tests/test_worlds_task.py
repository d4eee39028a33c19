"""The locomotion task on variable terrain: flat world unchanged, instances, spawn, terminations."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

from darlei import config as cfg
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from tests.worlds_support import task_cfg

XML = quadruped_xml()
FLAT_DIGESTS = {
    # sha256 of 50 steps of the flat task (obs, reward, terminated, truncated, final_obs), taken
    # from the code before the variable world was added: the flat world must not change
    "plain": "7a56a4cf8a4c5804d5c022e676211d8c150b32e8254b1dd4244737060f45a103",
    "collisions": "7b45e303fc61408ca3e55f70f8a5c0243169f77b8b1cfb720e9832e002d35d08",
}


def flat_digest(**kw) -> tuple[int, str]:
    task = LocomotionTask(XML, task_cfg(num_envs=16, episode_length=20, **kw), seed=3)
    h = hashlib.sha256()
    obs = task.reset()
    task.begin_training()
    h.update(obs.numpy().tobytes())
    t = torch.arange(16 * task.act_dim, dtype=torch.float32).view(16, task.act_dim)
    for s in range(50):
        obs, r, te, tr, info = task.step(torch.sin(0.37 * t + 0.5 * s) * 1.2)
        for x in (obs, r, te, tr, info["final_obs"]):
            h.update(x.numpy().tobytes())
    task.close()
    return task.obs_dim, h.hexdigest()


def test_flat_world_is_bit_for_bit_unchanged():
    assert task_cfg().world == "flat"
    assert flat_digest() == (44, FLAT_DIGESTS["plain"])
    assert flat_digest(collisions=True, env_radius=1.0) == (44, FLAT_DIGESTS["collisions"])


def variable(n: int = 8, seed: int = 0, **kw) -> LocomotionTask:
    kw.setdefault("terrain_instances", 64)
    return LocomotionTask(XML, task_cfg(num_envs=n, world="variable", **kw), seed=seed)


def test_height_map_is_appended_after_the_papers_columns():
    flat = LocomotionTask(XML, task_cfg(num_envs=8), seed=4)
    var = variable(8, seed=4)
    assert var.obs_dim == 44 + 209
    f, v = flat.reset(), var.reset()
    # on the flat start box the paper's columns mean (and are) the same as on the flat world
    torch.testing.assert_close(v[:, :44], f, rtol=0, atol=1e-6)
    assert v[:, 44:].abs().max() < 1e-6  # the start box is flat around the torso
    assert variable(2, height_map_resolution=1.0).obs_dim == 44 + 1410
    assert variable(2, height_map_resolution=0.0).obs_dim == 44
    m = var.arena.model  # the floor plane and one hfield of 64 tiles of 60 x 12 m
    assert m.ngeom == flat.arena.model.ngeom + 1 and m.nhfield == 1
    assert (m.hfield_nrow[0], m.hfield_ncol[0]) == (64 * 122 - 1, 601)
    for t in (flat, var):
        t.close()


def test_resets_land_on_many_instances_and_follow_the_seed():
    task = variable(64, seed=1)
    task.reset()
    first = task.world.tiles.clone()
    assert first.unique().numel() >= 30  # 64 draws from 64 instances
    np.testing.assert_allclose(task.origins[:, 1].numpy(),
                               task.world.tile_origins[first, 1].numpy())
    seen = set(first.tolist())
    for _ in range(5):
        task.reset()
        seen |= set(task.world.tiles.tolist())
    assert len(seen) == 64
    again = variable(64, seed=1)
    again.reset()
    assert torch.equal(again.world.tiles, first)
    other = variable(64, seed=2)
    other.reset()
    assert not torch.equal(other.world.tiles, first)
    assert not np.array_equal(other.world.heights, task.world.heights)
    for t in (task, again, other):
        t.close()


def test_spawn_keeps_the_clearance_above_uneven_ground():
    task = variable(4, seed=0, terrain_types=("hills",), terrain_instances=1)
    task.reset()
    # the usual spawn is on the flat start box: the MJCF's height above the ground
    torch.testing.assert_close(task._height, torch.full((4,), 0.33, dtype=torch.float64))
    # spawn env 0 on the first hill of its corridor instead
    cor = task.world.corridors[int(task.world.tiles[0])]
    hill = next(s for s in cor.segments if s.kind == "hills")
    x = 0.5 * (hill.start + hill.end) - task.cfg.world_options.terrain_start_flat  # its top, in spawn coords
    qpos = task._init_qpos[[0]].clone()
    qpos[0, 0] = x
    task.world.place(torch.tensor([0]), qpos, task.origins, task.targets)
    lay = task.world.layout
    reach = task._reach
    c0 = int(round((x - reach - lay.x0) / 0.1))
    c1 = int(round((x + reach - lay.x0) / 0.1))
    peak = cor.heights[:, c0:c1 + 1].max()
    assert peak > 0.5
    assert qpos[0, 2].item() == pytest.approx(0.33 + peak, abs=1e-5)
    # applied, it stands on the hill rather than inside it
    task.physics.set_state(torch.tensor([0]), qpos, torch.zeros(1, task._nv, dtype=torch.float64))
    for _ in range(20):
        _, _, term, _, _ = task.step(torch.zeros(4, task.act_dim))
        assert not term[0]
    ground = task.world.ground(task._qpos[[0], 0:2])
    assert task._qpos[0, 2].item() - ground.item() > 0.2
    task.close()


def put(task: LocomotionTask, env: int, x: float, y: float, height: float) -> None:
    """Move env's torso to (x, y) relative to its spawn origin, `height` above the ground."""
    q = task._qpos[[env]].clone()
    q[0, 0:2] = task.origins[env] + torch.tensor([x, y], dtype=torch.float64)
    q[0, 2] = task.world.ground(q[:, 0:2])[0] + height
    task.physics.set_state(torch.tensor([env]), q, torch.zeros(1, task._nv, dtype=torch.float64))


def test_fall_is_measured_above_the_ground_under_the_torso():
    task = variable(3, seed=0, terrain_types=("hills",))
    task.reset()
    cor = task.world.corridors[int(task.world.tiles[0])]
    hill = next(s for s in cor.segments if s.kind == "hills")
    top = 0.5 * (hill.start + hill.end) - task.cfg.world_options.terrain_start_flat
    put(task, 0, top, 0.0, 0.10)  # far above z = 0.165, but 0.1 m above the hill under it
    put(task, 1, top, 0.0, 0.33)  # standing on the hill
    _, reward, term, trunc, info = task.step(torch.zeros(3, task.act_dim))
    assert term.tolist() == [True, False, False] and not trunc.any()
    assert reward[0].item() == task.cfg.death_cost and reward[1].item() > 0
    assert info["final_obs"][0, 0].item() < task.termination_height  # height above the ground
    task.close()


def test_edges_of_the_corridor_end_the_episode():
    task = variable(5, seed=0)
    task.reset()
    c, o = task.cfg, task.cfg.world_options
    side = o.terrain_width / 2 - o.edge_margin + 0.1
    far = o.terrain_length - o.terrain_start_flat - o.edge_margin + 0.1
    back = -o.terrain_start_flat + o.edge_margin - 0.1
    put(task, 0, 2.0, side, 0.33)
    put(task, 1, 2.0, -side, 0.33)
    put(task, 2, back, 0.0, 0.33)
    put(task, 3, far, 0.0, 0.33)
    put(task, 4, 2.0, side - 0.3, 0.33)  # inside the margin's line: goes on
    _, reward, term, trunc, _ = task.step(torch.zeros(5, task.act_dim))
    assert term.tolist() == [True, True, True, False, False]
    assert trunc.tolist() == [False, False, False, True, False]  # the far end: walked it all
    assert (reward[:4] != c.death_cost).all()  # leaving is not a fall
    assert task._ep_len.tolist() == [0, 0, 0, 0, 1]
    task.close()


def test_same_seed_same_episodes_on_variable_terrain():
    def run(seed):
        task = variable(8, seed=seed, episode_length=30)
        out = [task.reset()]
        gen = torch.Generator().manual_seed(0)
        for _ in range(40):
            out.append(task.step(torch.rand(8, task.act_dim, generator=gen) * 2 - 1)[0])
        task.close()
        return torch.stack(out)
    a, b, c = run(5), run(5), run(6)
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.slow
def test_short_training_on_variable_terrain_runs_end_to_end():
    from darlei.contracts.job import make_job
    from darlei.rl.train import train

    config = cfg.override(cfg.preset("smoke"), [
        "task.world=variable", "task.num_envs=32", "task.episode_length=200",
        "train.total_steps=8192", "train.fitness_window=2048", "train.device=cpu"])
    result = train(make_job(config, 0, XML))
    assert result.env_steps >= 8192
    assert np.isfinite(result.fitness) and result.unstable_resets == 0
