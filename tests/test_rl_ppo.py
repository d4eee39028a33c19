"""PPO pieces checked against hand-computed values: GAE, clipped losses, bounds, KL, lr rule."""

import math

import pytest
import torch

from darlei import config as cfg
from darlei.config import PPOConfig
from darlei.errors import ConfigError
from darlei.rl.device import cpu_bfloat16, native_bfloat16
from darlei.rl.networks import VALUE_CLIP, ActorCritic, neg_log_prob
from darlei.rl.ppo import (
    PPO,
    actor_loss,
    adapt_lr,
    bounds_loss,
    critic_loss,
    gaussian_kl,
    value_targets,
)
from darlei.rl.runner import Runner
from darlei.rl.storage import gae_adv
from tests.fake_task import PointMassTask


def test_gae_hand_computed_with_termination():
    # env 0 runs on; env 1 falls at t=1 (done cuts the value chain).
    rewards = torch.tensor([[1.0, 1.0], [1.0, -2.0], [1.0, 1.0]])
    values = torch.full((3, 2), 0.5)
    dones = torch.tensor([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    adv = gae_adv(rewards, values, dones, torch.tensor([0.5, 0.5]), gamma=0.9, lam=0.8)
    expected = torch.tensor([[2.12648, -0.85], [1.634, -2.5], [0.95, 0.95]])
    torch.testing.assert_close(adv, expected, atol=1e-5, rtol=0)


def test_gae_lambda_one_is_discounted_return_minus_value():
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.zeros(3, 1)
    adv = gae_adv(rewards, values, torch.zeros(3, 1), torch.tensor([10.0]), gamma=0.5, lam=1.0)
    assert adv[0, 0].item() == pytest.approx(1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 10)


def test_actor_loss_hand_computed():
    old = torch.zeros(2)
    new = torch.tensor([-math.log(1.5), -math.log(0.5)])  # ratios 1.5 and 0.5
    adv = torch.tensor([1.0, -1.0])
    # sample 0: max(-1.5, -1.2) = -1.2; sample 1: max(0.5, 0.8) = 0.8
    assert actor_loss(old, new, adv, 0.2).item() == pytest.approx(-0.2, abs=1e-6)


def test_critic_loss_hand_computed_clipped_and_plain():
    old = torch.zeros(2)
    values = torch.tensor([0.5, -0.1])
    returns = torch.ones(2)
    # clipped: max(0.25, (0.2-1)^2=0.64) and max(1.21, 1.21)
    assert critic_loss(old, values, returns, 0.2).item() == pytest.approx(0.925)
    assert critic_loss(old, values, returns, None).item() == pytest.approx(0.73)


def test_bounds_loss_only_beyond_soft_bound():
    mu = torch.tensor([[1.5, 0.0], [-1.3, 1.0]])
    assert bounds_loss(mu, 1.1).item() == pytest.approx((0.16 + 0.04) / 2)
    assert bounds_loss(torch.tensor([[1.09, -1.09]]), 1.1).item() == 0.0


def test_gaussian_kl_known_values():
    z = torch.zeros(1, 1)
    assert gaussian_kl(z, torch.zeros(1), z, torch.zeros(1)).item() == 0.0
    one = torch.ones(1, 1)
    assert gaussian_kl(z, torch.zeros(1), one, torch.zeros(1)).item() == pytest.approx(0.5)
    # KL(new || old) as rl_games: new N(0, e^2), old N(0, 1): log(1/e) + e^2/2 - 0.5
    kl = gaussian_kl(z, torch.zeros(1), z, torch.ones(1)).item()
    assert kl == pytest.approx(math.exp(2) / 2 - 1.5)
    # and the other way round: new N(0, 1), old N(0, e^2): 1 + 1/(2 e^2) - 0.5
    kl = gaussian_kl(z, torch.ones(1), z, torch.zeros(1)).item()
    assert kl == pytest.approx(0.5 + 0.5 * math.exp(-2))


def test_neg_log_prob_matches_torch_normal():
    a, mu, log_std = torch.randn(5, 3), torch.randn(5, 3), torch.randn(3)
    ref = -torch.distributions.Normal(mu, log_std.exp()).log_prob(a).sum(-1)
    torch.testing.assert_close(neg_log_prob(a, mu, log_std), ref)


@pytest.mark.parametrize("kl, factor", [(0.02, 1 / 1.5), (0.0161, 1 / 1.5), (0.016, 1.0),
                                        (0.008, 1.0), (0.004, 1.0), (0.0039, 1.5), (0.0, 1.5)])
def test_adaptive_lr_legacy_rule(kl, factor):
    cfg = PPOConfig()
    assert adapt_lr(1e-3, kl, cfg) == pytest.approx(1e-3 * factor)


def test_adaptive_lr_bounds_and_fixed_schedule():
    cfg = PPOConfig(lr_min=1e-6, lr_max=1e-2)
    assert adapt_lr(1.2e-6, 1.0, cfg) == 1e-6
    assert adapt_lr(9e-3, 0.0, cfg) == 1e-2
    assert adapt_lr(3e-4, 1.0, PPOConfig(lr_schedule="fixed")) == 3e-4


def test_every_linear_bias_starts_at_zero():
    net = ActorCritic(5, 2, PPOConfig())
    linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    assert len(linears) == 5  # three trunk layers, the mean and the value head
    for m in linears:
        assert torch.count_nonzero(m.bias) == 0
        assert torch.count_nonzero(m.weight) == m.weight.numel()


def test_value_targets_normalize_values_before_returns_enter_and_clamp():
    net = ActorCritic(3, 1, PPOConfig())
    g = torch.Generator().manual_seed(0)
    values = torch.randn(4000, generator=g) * 3 + 1
    returns = values + 2
    returns[0] = 1e4  # far beyond 5 sd: clamped
    v_n, r_n = value_targets(net, values, returns)
    v64, both = values.double(), torch.cat([values, returns]).double()
    exp_v = (v64 - v64.mean()) / torch.sqrt(v64.var(unbiased=False) + 1e-5)
    exp_r = (returns.double() - both.mean()) / torch.sqrt(both.var(unbiased=False) + 1e-5)
    torch.testing.assert_close(v_n.double(), exp_v.clamp(-5, 5), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(r_n.double(), exp_r.clamp(-5, 5), atol=1e-4, rtol=1e-4)
    assert r_n[0].item() == VALUE_CLIP
    # the value head's output is clamped before it is denormalized (rl_games' denorm)
    assert net.denorm_value(torch.tensor([50.0])).item() == pytest.approx(
        net.denorm_value(torch.tensor([VALUE_CLIP])).item())
    off = ActorCritic(3, 1, PPOConfig(normalize_value=False))
    v2, r2 = value_targets(off, values, returns)
    assert v2 is values and r2 is returns


def _collected(**sets) -> Runner:
    """A runner on the fake task with one rollout collected: 8 envs x 8 steps, 4 minibatches."""
    c = cfg.override(cfg.preset("smoke"), ["ppo.horizon=8", "ppo.minibatch_size=16",
                                          "ppo.normalize_input=false", "train.torch_threads=1"])
    c = cfg.override(c, [f"{k}={v}" for k, v in sets.items()])
    runner = Runner(PointMassTask(num_envs=8, seed=0), c.ppo, c.train, seed=0)
    runner._obs = runner.task.reset()
    runner.collect()
    return runner


def _freeze(ppo: PPO) -> None:
    """Learning rate 0 under the fixed schedule: Adam's steps leave every parameter as it is."""
    assert ppo.cfg.lr_schedule == "fixed"
    ppo.lr = 0.0
    for g in ppo.opt.param_groups:
        g["lr"] = 0.0


def test_kl_is_zero_in_every_mini_epoch_when_the_policy_does_not_change():
    runner = _collected(**{"ppo.lr_schedule": "fixed", "ppo.cpu_bfloat16": "off"})
    assert runner.ppo.precision == "float32"
    _freeze(runner.ppo)
    stats = runner.ppo.update(runner.buf)
    assert stats.epoch_kl == (0.0, 0.0, 0.0, 0.0)


def test_bfloat16_trunk_leaves_only_rounding_in_the_first_kl_and_none_after():
    """With the trunk in bfloat16 the first visit compares the float32 rollout's means with the
    bfloat16 trunk's: a KL of rounding only, far below the adaptive rule's threshold; the next
    visits repeat the same bfloat16 products, so their KL is exactly 0."""
    runner = _collected(**{"ppo.lr_schedule": "fixed", "ppo.cpu_bfloat16": "on"})
    assert runner.ppo.precision == "bfloat16"
    _freeze(runner.ppo)
    stats = runner.ppo.update(runner.buf)
    assert 0.0 < stats.epoch_kl[0] < 1e-4 * runner.cfg.kl_threshold
    assert stats.epoch_kl[1:] == (0.0, 0.0, 0.0)


def test_bfloat16_update_follows_the_float32_update_closely():
    """The same update from the same state in both precisions: the losses agree to bfloat16's
    resolution and the parameters move alike, but not bit for bit (the bfloat16 path ran)."""
    moved = {}
    for mode in ("off", "on"):
        runner = _collected(**{"ppo.cpu_bfloat16": mode})
        before = [p.detach().clone() for p in runner.net.parameters()]
        stats = runner.ppo.update(runner.buf)
        step = torch.cat([(p.detach() - q).flatten()
                          for p, q in zip(runner.net.parameters(), before, strict=True)])
        moved[mode] = (stats, step)
    (s32, d32), (s16, d16) = moved["off"], moved["on"]
    assert s16.actor_loss == pytest.approx(s32.actor_loss, rel=0.05, abs=1e-3)
    assert s16.critic_loss == pytest.approx(s32.critic_loss, rel=0.05)
    assert torch.nn.functional.cosine_similarity(d16, d32, dim=0) > 0.95
    assert not torch.equal(d16, d32)


def test_cpu_bfloat16_resolves_per_device():
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert cpu_bfloat16("on", cpu) and not cpu_bfloat16("off", cpu)
    assert cpu_bfloat16("auto", cpu) == native_bfloat16()
    assert not any(cpu_bfloat16(m, cuda) for m in ("auto", "on", "off"))
    with pytest.raises(ConfigError, match="ppo.cpu_bfloat16 must be one of auto, on, off"):
        PPOConfig(cpu_bfloat16="yes")


def test_kl_measures_one_visit_of_change_not_the_distance_to_the_rollout():
    """rl_games writes each minibatch's new mean and sigma back as its next reference: after the
    policy moved away from the rollout's, an update that does not move it any further shows a
    KL only in its first mini-epoch (against the rollout), none in the next ones."""
    runner = _collected(**{"ppo.lr_schedule": "fixed", "ppo.learning_rate": 3e-3})
    moved = runner.ppo.update(runner.buf)
    assert all(kl > 0 for kl in moved.epoch_kl)
    frozen = PPO(runner.net, runner.cfg, runner.device)
    _freeze(frozen)
    before = [p.detach().clone() for p in runner.net.parameters()]
    stats = frozen.update(runner.buf)
    assert stats.epoch_kl[0] > 1e-6
    assert stats.epoch_kl[1:] == (0.0, 0.0, 0.0)
    for p, q in zip(runner.net.parameters(), before, strict=True):
        assert torch.equal(p, q)

