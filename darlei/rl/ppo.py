"""The PPO update of rl_games' a2c_continuous, as DARLEI configured it (spec §3.1).

loss = actor + 0.5 * critic_coef * critic - entropy_coef * entropy + bounds_loss_coef * bounds,
with the clipped surrogate for the actor, the clipped value loss for the critic (on normalized
values), and after every minibatch the legacy adaptive learning rate driven by the KL between
the old and new Gaussian policies.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch

from darlei.config import PPOConfig
from darlei.rl.networks import ActorCritic, neg_log_prob
from darlei.rl.storage import RolloutBuffer


def actor_loss(neglogp_old: torch.Tensor, neglogp: torch.Tensor, adv: torch.Tensor,
               clip: float) -> torch.Tensor:
    """Mean clipped surrogate loss, max(-A r, -A clip(r, 1-e, 1+e))."""
    ratio = torch.exp(neglogp_old - neglogp)
    return torch.max(-adv * ratio, -adv * ratio.clamp(1.0 - clip, 1.0 + clip)).mean()


def critic_loss(values_old: torch.Tensor, values: torch.Tensor, returns: torch.Tensor,
                clip: float | None) -> torch.Tensor:
    """Mean squared value error; with `clip`, the max of the plain and the clipped errors."""
    loss = (values - returns).square()
    if clip is not None:
        clipped = values_old + (values - values_old).clamp(-clip, clip)
        loss = torch.max(loss, (clipped - returns).square())
    return loss.mean()


def bounds_loss(mu: torch.Tensor, soft: float) -> torch.Tensor:
    """Squared excess of the policy means beyond +-soft, summed over dims, mean over samples."""
    high = (mu - soft).clamp_min(0.0).square()
    low = (mu + soft).clamp_max(0.0).square()
    return (high + low).sum(-1).mean()


def gaussian_kl(mu_old: torch.Tensor, log_std_old: torch.Tensor, mu: torch.Tensor,
                log_std: torch.Tensor) -> torch.Tensor:
    """Mean KL(old || new) of diagonal Gaussians, summed over action dims."""
    var_old, var = torch.exp(2 * log_std_old), torch.exp(2 * log_std)
    kl = log_std - log_std_old + (var_old + (mu_old - mu).square()) / (2 * var) - 0.5
    return kl.sum(-1).mean()


def adapt_lr(lr: float, kl: float, cfg: PPOConfig) -> float:
    """rl_games' legacy adaptive rule: /1.5 above 2x the KL threshold, x1.5 below half of it."""
    if cfg.lr_schedule != "adaptive":
        return lr
    if kl > 2.0 * cfg.kl_threshold:
        lr = max(lr / 1.5, cfg.lr_min)
    elif kl < 0.5 * cfg.kl_threshold:
        lr = min(lr * 1.5, cfg.lr_max)
    return lr


@dataclass
class UpdateStats:
    """Means over the minibatches of one update."""

    actor_loss: float
    critic_loss: float
    bounds_loss: float
    entropy: float
    kl: float
    lr: float
    sigma: float


class PPO:
    """Owns the optimizer and the current learning rate of one actor-critic."""

    def __init__(self, net: ActorCritic, cfg: PPOConfig, device: torch.device,
                 generator: torch.Generator) -> None:
        self.net, self.cfg, self.device, self.gen = net, cfg, device, generator
        self.lr = cfg.learning_rate
        self.opt = torch.optim.Adam(net.parameters(), lr=self.lr, eps=1e-8)
        self.amp = cfg.mixed_precision and device.type == "cuda"
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp)

    def _autocast(self) -> contextlib.AbstractContextManager:
        if self.amp:
            return torch.autocast("cuda", dtype=torch.float16)
        return contextlib.nullcontext()

    def update(self, buf: RolloutBuffer) -> UpdateStats:
        """Mini-epochs of minibatch steps over the rollout in `buf` (GAE already computed)."""
        cfg, net = self.cfg, self.net
        n = buf.horizon * buf.num_envs
        obs = buf.obs.reshape(n, -1)
        if net.normalize_input:
            net.obs_norm.update(obs)
        obs_n = net.norm_obs(obs)
        actions = buf.actions.reshape(n, -1)
        mu_old = buf.mu.reshape(n, -1)
        log_std_old = self._log_std_old
        neglogp_old = buf.neglogp.reshape(n)
        values = buf.values.reshape(n)
        returns = buf.returns.reshape(n)
        adv = buf.advantages.reshape(n)
        if cfg.normalize_advantage:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        if net.normalize_value:  # rl_games updates the value statistics with values and returns
            net.value_norm.update(values.unsqueeze(1))
            net.value_norm.update(returns.unsqueeze(1))
        values_n, returns_n = net.norm_value(values), net.norm_value(returns)
        mb = min(cfg.minibatch_size, n)
        sums = torch.zeros(5, dtype=torch.float64)
        count = 0
        clip_v = cfg.clip_ratio if cfg.clip_value else None
        for _ in range(cfg.mini_epochs):
            perm = torch.randperm(n, generator=self.gen).to(self.device)
            for start in range(0, n - mb + 1, mb):
                idx = perm[start:start + mb]
                with self._autocast():
                    mu, log_std, v = net(obs_n[idx])
                    nlp = neg_log_prob(actions[idx], mu, log_std)
                    a_loss = actor_loss(neglogp_old[idx], nlp, adv[idx], cfg.clip_ratio)
                    c_loss = critic_loss(values_n[idx], v, returns_n[idx], clip_v)
                    b_loss = bounds_loss(mu, cfg.bounds_soft)
                    entropy = (log_std + 0.5 * 2.8378770664093453).sum()
                    loss = (a_loss + 0.5 * cfg.critic_coef * c_loss
                            - cfg.entropy_coef * entropy + cfg.bounds_loss_coef * b_loss)
                self.opt.zero_grad(set_to_none=True)
                self.scaler.scale(loss).backward()
                if cfg.truncate_grads:
                    self.scaler.unscale_(self.opt)
                    torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_norm)
                self.scaler.step(self.opt)
                self.scaler.update()
                with torch.no_grad():
                    kl = gaussian_kl(mu_old[idx], log_std_old, mu.float(), log_std.float())
                    stats = torch.stack([a_loss.detach().float(), c_loss.detach().float(),
                                         b_loss.detach().float(), entropy.detach().float(), kl])
                kl_f = float(kl)
                self.lr = adapt_lr(self.lr, kl_f, cfg)
                for g in self.opt.param_groups:
                    g["lr"] = self.lr
                sums += stats.double().cpu()
                count += 1
        s = (sums / max(count, 1)).tolist()
        return UpdateStats(actor_loss=s[0], critic_loss=s[1], bounds_loss=s[2], entropy=s[3],
                           kl=s[4], lr=self.lr, sigma=float(net.log_std.detach().exp().mean()))

    def begin_rollout(self) -> None:
        """Remember the state-independent log-sigma that the coming rollout is sampled with."""
        self._log_std_old = self.net.log_std.detach().clone()
