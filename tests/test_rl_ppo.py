"""PPO pieces checked against hand-computed values: GAE, clipped losses, bounds, KL, lr rule."""

import math

import pytest
import torch

from darlei.config import PPOConfig
from darlei.rl.networks import neg_log_prob
from darlei.rl.ppo import actor_loss, adapt_lr, bounds_loss, critic_loss, gaussian_kl
from darlei.rl.storage import gae_adv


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
    assert gaussian_kl(z, torch.zeros(1), torch.ones(1, 1), torch.zeros(1)).item() == pytest.approx(0.5)
    # KL(N(0,1) || N(0, e^2)) = 1 + 1/(2 e^2) - 0.5
    kl = gaussian_kl(z, torch.zeros(1), z, torch.ones(1)).item()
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
