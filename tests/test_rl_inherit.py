"""Inheritance (evolution.inherit = parent): a child's policy starts from its parent's, mapped by
limb and joint names, so that on what the two bodies share the child acts as the parent did."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from darlei import config as cfg
from darlei.contracts.job import TrainJob, make_job
from darlei.errors import CheckpointError, ConfigError, GenomeError
from darlei.morphology.genome import Genome
from darlei.morphology.mjcf import genome_xml, to_xml
from darlei.morphology.mutate import delete_limb, grow_limb
from darlei.morphology.sample import initial_pool
from darlei.morphology.validate import validate
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.inherit import inherit_state, layout, warm_start
from darlei.rl.networks import ActorCritic
from darlei.store.db import Store

CONFIG = cfg.preset("smoke")
MORPH = CONFIG.morphology


def parent_net(obs_dim: int, act_dim: int, seed: int = 0) -> ActorCritic:
    """A network that looks trained: random weights, biases, log-std and normaliser statistics
    (so that a column copied to the wrong place shows)."""
    torch.manual_seed(seed)
    net = ActorCritic(obs_dim, act_dim, CONFIG.ppo)
    with torch.no_grad():
        for name, p in net.named_parameters():
            p.add_(torch.randn_like(p) * (0.3 if name.endswith("bias") or name == "log_std"
                                          else 0.1))
        net.obs_norm.mean.copy_(torch.randn(obs_dim, dtype=torch.float64))
        net.obs_norm.var.copy_(torch.rand(obs_dim, dtype=torch.float64) * 4 + 0.1)
        net.obs_norm.count.fill_(5e5)
        net.value_norm.mean.fill_(3.0)
        net.value_norm.var.fill_(2.0)
    return net


def child_of(parent: ActorCritic, p_xml: str, c_xml: str, seed: int = 1) -> ActorCritic:
    """The child's network: a fresh one (another seed) with the parent's policy mapped in."""
    lp, lc = layout(p_xml, False), layout(c_xml, False)
    torch.manual_seed(seed)
    child = ActorCritic(len(lc.obs), len(lc.actions), CONFIG.ppo)
    child.load_state_dict(inherit_state(child.state_dict(), parent.state_dict(), lp, lc))
    return child


def paired_obs(parent: ActorCritic, p_xml: str, c_xml: str, n: int = 64, seed: int = 2
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """(parent obs, child obs) of n states that agree on every entry both bodies share. The
    parent's entries the child lacks sit at the parent's normaliser mean (0 after normalising:
    the child cannot see them, so they must not move the parent); the child's new entries are
    random (their weights are zero, so any value works)."""
    lp, lc = layout(p_xml, False), layout(c_xml, False)
    g = torch.Generator().manual_seed(seed)
    po = parent.obs_norm.mean.float().repeat(n, 1)
    shared = {k: i for i, k in enumerate(lp.obs) if k in set(lc.obs)}
    for i in shared.values():
        po[:, i] = torch.randn(n, generator=g) * 2
    co = torch.randn(n, len(lc.obs), generator=g) * 5
    for j, k in enumerate(lc.obs):
        if k in shared:
            co[:, j] = po[:, shared[k]]
    return po, co


def mutated(op, genome: Genome, want=lambda g, c: True) -> Genome:
    """The first valid child `op` makes of `genome` over seeds 0, 1, ... that satisfies `want`."""
    for s in range(500):
        child = op(genome, MORPH, np.random.default_rng(s))
        if child is None or child.body_equal(genome) or not want(genome, child):
            continue
        try:
            validate(child, MORPH)
        except GenomeError:
            continue
        return child.with_id("child", genome.id, op.__name__)
    raise AssertionError(f"{op.__name__} made no valid child of {genome.id}")


def shared_actions(p_xml: str, c_xml: str) -> tuple[list[int], list[int]]:
    lp, lc = layout(p_xml, False), layout(c_xml, False)
    both = [m for m in lc.actions if m in lp.actions]
    return [lp.actions.index(m) for m in both], [lc.actions.index(m) for m in both]


GENOMES = initial_pool(MORPH, 4, seed=5)


def test_layout_matches_the_task() -> None:
    from darlei.tasks.locomotion import LocomotionTask

    genome = max(GENOMES, key=lambda g: len(g.leaves()))
    xml = to_xml(genome, MORPH)
    task_cfg = cfg.override(CONFIG, ["task.num_envs=1"]).task
    task = LocomotionTask(xml, task_cfg, 0, device="cpu")
    try:
        lay = layout(xml, False)
        assert len(lay.obs) == task.obs_dim and len(lay.actions) == task.act_dim
        feet = [k[1] for k in lay.obs if k[0] == "force"]
        assert tuple(feet) == task.body.feet
        assert len(layout(xml, True).obs) == task.obs_dim + 4 * len(feet)
    finally:
        task.close()
    assert lay.actions == tuple(f"limb{h.axis}/{limb.id}" for limb in _depth_first(genome)
                                for h in limb.hinges)


def test_the_height_map_columns_map_one_to_one() -> None:
    """On variable terrain the layout covers the task's height-map columns, and a mutated
    child takes the parent's first-layer columns of the height map unchanged."""
    from darlei.tasks.locomotion import LocomotionTask
    from darlei.worlds.registry import world_obs_size

    genome = GENOMES[1]
    xml = to_xml(genome, MORPH)
    task_cfg = cfg.override(CONFIG, ["task.num_envs=1", "task.world=variable",
                                     "task.variable.terrain_instances=2"]).task
    extra = world_obs_size(task_cfg)
    task = LocomotionTask(xml, task_cfg, 0, device="cpu")
    try:
        assert extra > 0 and len(layout(xml, False, extra).obs) == task.obs_dim
    finally:
        task.close()
    child_g = mutated(grow_limb, genome, lambda g, c: True)
    c_xml = to_xml(child_g, MORPH)
    lp, lc = layout(xml, False, extra), layout(c_xml, False, extra)
    parent = parent_net(len(lp.obs), len(lp.actions))
    torch.manual_seed(1)
    fresh = ActorCritic(len(lc.obs), len(lc.actions), CONFIG.ppo)
    child = fresh.state_dict()
    child = inherit_state(child, parent.state_dict(), lp, lc)
    w_p, w_c = parent.state_dict()["trunk.0.weight"], child["trunk.0.weight"]
    assert torch.equal(w_c[:, -extra:], w_p[:, -extra:])
    assert torch.equal(child["obs_norm.mean"][-extra:], parent.obs_norm.mean[-extra:])


def _depth_first(genome: Genome, parent: int | None = None) -> list:
    out = []
    for limb in genome.children(parent):
        out += [limb, *_depth_first(genome, limb.id)]
    return out


def test_identical_child_gets_an_identical_policy(tmp_path: Path) -> None:
    genome = GENOMES[0]
    p_xml = to_xml(genome, MORPH)
    c_xml = to_xml(genome.with_id("c00004", genome.id, "none"), MORPH)
    lay = layout(p_xml, False)
    parent = parent_net(len(lay.obs), len(lay.actions))
    # through the checkpoint's bytes, as a job carries them
    path = save_checkpoint(tmp_path / "checkpoint.pt", parent, CONFIG, p_xml, env_steps=7, seed=0)
    torch.manual_seed(9)
    child = ActorCritic(len(lay.obs), len(lay.actions), CONFIG.ppo)
    child.load_state_dict(warm_start(path.read_bytes(), c_xml, False)(child))
    obs = torch.randn(128, len(lay.obs)) * 3
    assert torch.equal(child.act(obs), parent.act(obs))
    _, p_std, p_v = parent(parent.norm_obs(obs))
    _, c_std, c_v = child(child.norm_obs(obs))
    assert torch.equal(p_std, c_std)
    assert torch.equal(parent.denorm_value(p_v), child.denorm_value(c_v))


def test_grow_limb_keeps_the_shared_joints_actions() -> None:
    # grow from the end of a foot, so the parent also loses a foot input (a dropped entry)
    genome = GENOMES[1]
    leaves = {limb.id for limb in genome.leaves()}
    child_g = mutated(grow_limb, genome, lambda g, c: any(
        limb.parent in leaves for limb in c.limbs if limb.id >= g.next_limb_id))
    p_xml, c_xml = to_xml(genome, MORPH), to_xml(child_g, MORPH)
    lp, lc = layout(p_xml, False), layout(c_xml, False)
    assert len(lc.actions) > len(lp.actions) and set(lp.actions) <= set(lc.actions)
    assert set(lp.obs) - set(lc.obs)  # a foot became a knee
    parent = parent_net(len(lp.obs), len(lp.actions))
    child = child_of(parent, p_xml, c_xml)
    pi, ci = shared_actions(p_xml, c_xml)
    po, co = paired_obs(parent, p_xml, c_xml)
    pa, ca = parent.act(po), child.act(co)
    assert torch.allclose(ca[:, ci], pa[:, pi], atol=1e-6)
    # the new inputs do not matter: other values on them, the same actions on shared joints
    _, co2 = paired_obs(parent, p_xml, c_xml, seed=2)
    new = [j for j, k in enumerate(lc.obs) if k not in set(lp.obs)]
    co2[:, new] = -co2[:, new] * 3
    assert torch.allclose(child.act(co2)[:, ci], pa[:, pi], atol=1e-6)
    # new joints: a fresh head row (the fresh network's) and the fresh log-std
    torch.manual_seed(1)
    fresh = ActorCritic(len(lc.obs), len(lc.actions), CONFIG.ppo)
    new_a = [j for j, m in enumerate(lc.actions) if m not in lp.actions]
    assert new_a
    assert torch.equal(child.mu.weight[new_a], fresh.mu.weight[new_a])
    assert torch.equal(child.log_std[new_a], fresh.log_std[new_a])
    assert not child.trunk[0].weight[:, new].any()
    assert torch.equal(child.obs_norm.mean[new], fresh.obs_norm.mean[new])


def test_delete_limb_keeps_the_remaining_joints_actions() -> None:
    genome = max(GENOMES, key=lambda g: g.num_limbs)
    child_g = mutated(delete_limb, genome)
    p_xml, c_xml = to_xml(genome, MORPH), to_xml(child_g, MORPH)
    lp, lc = layout(p_xml, False), layout(c_xml, False)
    assert set(lc.actions) < set(lp.actions)
    parent = parent_net(len(lp.obs), len(lp.actions), seed=3)
    child = child_of(parent, p_xml, c_xml)
    pi, ci = shared_actions(p_xml, c_xml)
    po, co = paired_obs(parent, p_xml, c_xml)
    assert torch.allclose(child.act(co)[:, ci], parent.act(po)[:, pi], atol=1e-6)
    assert torch.equal(child.value_norm.mean, parent.value_norm.mean)


def test_other_networks_are_refused() -> None:
    xml = to_xml(GENOMES[0], MORPH)
    lay = layout(xml, False)
    parent = parent_net(len(lay.obs), len(lay.actions))
    wide = cfg.override(CONFIG, ["ppo.hidden_sizes=[32]"]).ppo
    other = ActorCritic(len(lay.obs), len(lay.actions), wide)
    with pytest.raises(CheckpointError, match="hidden_sizes") as e:
        inherit_state(other.state_dict(), parent.state_dict(), lay, lay)
    assert "only in the" in str(e.value)  # it names the layers that differ
    with pytest.raises(CheckpointError, match="not a darlei checkpoint|unreadable") as e:
        warm_start(b"PK\x03\x04 junk", xml, False)
    assert "unknown error" not in str(e.value)


def test_job_carries_the_parent_as_data(tmp_path: Path) -> None:
    c = cfg.override(CONFIG, ["train.total_steps=4096", "train.inherited_steps=1024"])
    g = GENOMES[0]
    xml = genome_xml(g.to_json(), c.morphology)
    job = make_job(c, 1, xml, parent_checkpoint=b"\x00\xffPK", parent_id="g0001")
    assert TrainJob.from_dict(json.loads(json.dumps(job.to_dict()))) == job
    assert pickle.loads(pickle.dumps(job)) == job
    assert job.inherits and job.total_steps() == 1024
    fresh = make_job(c, 1, xml)
    assert not fresh.inherits and fresh.total_steps() == 4096
    same = make_job(cfg.override(c, ["train.inherited_steps=0"]), 1, xml,
                    parent_checkpoint=b"x", parent_id="g")
    assert same.total_steps() == 4096
    with pytest.raises(ConfigError, match="parent checkpoint"):
        make_job(c, 1, xml, parent_id="g0001")
    with pytest.raises(ConfigError, match="inherit"):
        cfg.override(CONFIG, ["evolution.inherit=grandparent"])
    assert CONFIG.evolution.inherit == "none"


def test_train_on_task_starts_from_the_given_state() -> None:
    from darlei.rl.train import train_on_task
    from tests.fake_task import PointMassTask

    c = cfg.override(CONFIG, ["ppo.horizon=4", "ppo.minibatch_size=64", "train.total_steps=64",
                              "train.fitness_window=16"])
    start = parent_net(PointMassTask.obs_dim, PointMassTask.act_dim, seed=4)
    seen = {}

    def initial_state(net: ActorCritic) -> dict:
        seen["fresh"] = {k: v.clone() for k, v in net.state_dict().items()}
        return start.state_dict()

    result = train_on_task(PointMassTask(16), c, 0, None, initial_state=initial_state,
                           total_steps=128, inherited_from="g0003")
    assert result.inherited_from == "g0003" and result.env_steps == 128
    fresh = train_on_task(PointMassTask(16), c, 0, None)
    assert fresh.inherited_from is None and fresh.env_steps == 64
    assert fresh.curve[0]["sigma"] != result.curve[0]["sigma"]  # log-std came from `start`
    assert not torch.equal(seen["fresh"]["log_std"], start.log_std)
    from darlei.rl.runner import Runner

    runner = Runner(PointMassTask(16), c.ppo, c.train, 0, initial_state=initial_state)
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in runner.net.state_dict().items())


def test_engine_sends_the_parents_checkpoint_or_trains_from_scratch(tmp_path: Path) -> None:
    import dataclasses

    from darlei.evolution.engine import Engine, _insert_initial
    from darlei.execution.executors import LocalExecutor
    from darlei.store.artifacts import RunLayout

    config = cfg.override(CONFIG, ["evolution.population=2", "evolution.inherit=parent"])
    layout_ = RunLayout(tmp_path)
    with Store.create(tmp_path, config) as store:
        _insert_initial(store, config)
        a, b = store.agents()
        engine = Engine(tmp_path, config, store, LocalExecutor(1))  # never submitted to
        child = dataclasses.replace(b, id="c00002", parent_id=a.id)
        assert engine._parent_policy(a) == (b"", "")  # the initial population starts fresh
        data, note = engine._parent_policy(child)
        assert data == b"" and "no usable checkpoint" in note  # the parent has none
        ck = layout_.agent_dir(a.id) / "checkpoint.pt"
        ck.parent.mkdir(parents=True)
        ck.write_bytes(b"PK\x03\x04 truncated")
        assert engine._parent_policy(child)[0] == b""
        xml = to_xml(Genome.from_json(a.genome_json), MORPH)
        lay = layout(xml, False)
        save_checkpoint(ck, parent_net(len(lay.obs), len(lay.actions)), config, xml,
                        env_steps=1, seed=0)
        data, note = engine._parent_policy(child)
        assert data == ck.read_bytes() and a.id in note
        plain = Engine(tmp_path, CONFIG, store, LocalExecutor(1))
        assert plain._parent_policy(child) == (b"", "")  # inherit = none


@pytest.mark.slow
def test_inheriting_evolution_completes_and_resumes_after_sigkill(tmp_path: Path) -> None:
    from tests.kill_support import kill_after, resume_command
    from tests.test_evolution_engine import lineage_key

    extra = [f"--set={s}" for s in (
        "task.num_envs=32", "task.episode_length=100", "train.total_steps=2048",
        "train.inherited_steps=1024", "train.fitness_window=1024", "ppo.minibatch_size=512",
        "evolution.population=2", "evolution.tournaments_per_generation=1",
        "evolution.generations=5", "evolution.inherit=parent")]
    new = [sys.executable, "-m", "darlei", "evolve", "--preset", "smoke", "--seed", "4",
           "--workers", "1", "--json"]

    def records(run: Path) -> list:
        with Store.open(run, readonly=True) as store:
            return store.agents()

    ref = tmp_path / "ref"
    subprocess.run([*new, "--run-dir", str(ref), *extra], check=True, capture_output=True,
                   timeout=600)
    expected = records(ref)
    assert [r.status for r in expected] == ["done"] * 7
    for r in expected:
        assert r.measured("inherited_from") == r.parent_id  # None for the initial population
        assert r.env_steps == (2048 if r.parent_id is None else 1024)
    run = tmp_path / "run"
    counts = kill_after([*new, "--run-dir", str(run), *extra], run, 3)
    assert 0 < counts["done"] < 7  # killed mid-run
    subprocess.run(resume_command(run), check=True, capture_output=True, timeout=600)
    got = records(run)
    assert lineage_key(got) == lineage_key(expected)
    assert [r.measured("inherited_from") for r in got] == [r.measured("inherited_from") for r in expected]
