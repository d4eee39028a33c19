"""Checkpoints: round trip with normalizer statistics; truncated, foreign and mismatched files."""

import re

import pytest
import torch

from darlei import config as cfg
from darlei.errors import CheckpointError
from darlei.rl.checkpoint import (
    describe,
    load_policy,
    read_checkpoint,
    save_checkpoint,
    state_mismatch,
)
from darlei.rl.networks import ActorCritic


def _net(obs_dim=7, act_dim=3) -> ActorCritic:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = ActorCritic(obs_dim, act_dim, cfg.PPOConfig(hidden_sizes=(32, 16)))
    net.obs_norm.update(torch.randn(50, obs_dim) * 4 + 1)
    net.value_norm.update(torch.randn(50, 1) * 2 - 3)
    with torch.no_grad():
        net.log_std.fill_(-0.5)
    return net


def _config():
    return cfg.override(cfg.preset("smoke"), ["ppo.hidden_sizes=[32,16]"])


def test_round_trip_keeps_policy_and_normalizers(tmp_path):
    net = _net()
    path = save_checkpoint(tmp_path / "c.pt", net, _config(), "<mujoco/>", env_steps=5, seed=9)
    # weights_only loading is what read_checkpoint uses; check it directly too
    assert torch.load(path, weights_only=True)["format"] == "darlei-ppo-checkpoint"
    loaded, config, raw = load_policy(path, obs_dim=7, act_dim=3)
    assert config == _config() and raw["seed"] == 9 and raw["xml"] == "<mujoco/>"
    for key, value in net.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    assert loaded.obs_norm.count.item() == pytest.approx(50, abs=1e-3)
    obs = torch.randn(4, 7)
    torch.testing.assert_close(loaded.act(obs), net.act(obs))
    v = torch.randn(4)
    torch.testing.assert_close(loaded.denorm_value(v), net.denorm_value(v))


def test_truncated_checkpoint(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _net(), _config(), "", env_steps=0, seed=0)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        read_checkpoint(path)


@pytest.mark.parametrize("content", [b"hello, not a checkpoint", b""])
def test_foreign_bytes(tmp_path, content):
    path = tmp_path / "x.pt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="x.pt"):
        read_checkpoint(path)


def test_foreign_torch_file(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, path)
    with pytest.raises(CheckpointError, match="not a darlei checkpoint"):
        read_checkpoint(path)


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        read_checkpoint(tmp_path / "none.pt")


def test_mismatched_dims_and_network(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _net(), _config(), "", env_steps=0, seed=0)
    with pytest.raises(CheckpointError, match="obs_dim 7, the task has 9"):
        load_policy(path, obs_dim=9)
    with pytest.raises(CheckpointError, match="act_dim 3, the task has 2"):
        load_policy(path, act_dim=2)
    data = torch.load(path, weights_only=True)
    data["config"]["ppo"]["hidden_sizes"] = [64, 16]
    torch.save(data, path)
    with pytest.raises(CheckpointError, match="does not match the network") as e:
        load_policy(path)  # says which parameters differ, not torch's first line
    assert "Error(s)" not in str(e.value)
    assert "trunk.0.weight is 64x7 in the file, 64x7" not in str(e.value)
    assert re.search(r"is \d+x\d+ in the file, \d+x\d+ in the network", str(e.value))
    data["version"] = 99
    torch.save(data, path)
    with pytest.raises(CheckpointError, match="version 99"):
        read_checkpoint(path)


def test_state_mismatch_names_what_differs():
    want = {"a": torch.zeros(2, 3), "b": torch.zeros(1), "s": torch.zeros(())}
    assert state_mismatch(want, dict(want)) is None
    got = {"a": torch.zeros(2, 4), "c": torch.zeros(()), "s": torch.zeros(())}
    assert state_mismatch(want, got) == ("missing b; not in the network: c; a is 2x4 in the "
                                         "file, 2x3 in the network")
    many = {f"k{i}": torch.zeros(1) for i in range(5)}
    assert state_mismatch(many, {}) == "missing k0, k1, k2 and 2 more"
    assert describe(KeyError("config")) == "no 'config' in it"
    assert describe(RuntimeError()) == "RuntimeError"  # not "unknown error"
