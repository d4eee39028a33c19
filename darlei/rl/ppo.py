"""The PPO update of rl_games' a2c_continuous with the Isaac Gym Ant settings DARLEI used.

loss = actor + 0.5 * critic_coef * critic - entropy_coef * entropy + bounds_loss_coef * bounds,
with the clipped surrogate for the actor, the clipped value loss for the critic (on normalized
values), and after every minibatch the legacy adaptive learning rate driven by the KL between
the minibatch's policy now and at its previous visit (the rollout's policy at the first visit).

As in rl_games (1.4.0 to 1.6.5): the batch is laid out env-major (each env's `horizon` steps
together) and cut into contiguous minibatches, visited in the same order every mini-epoch; each
minibatch's new mean and sigma are written back as the reference of its next visit, so the KL
measures one step of change and does not pile up over the mini-epochs (it did here when every
minibatch was compared with the rollout's policy: the learning rate was cut again and again).

Not in rl_games: on a CPU with bfloat16 matrix units (`ppo.cpu_bfloat16`, auto) the trunk's
forward and backward passes run under bfloat16 autocast, the heads, losses, KL and Adam in
float32; that makes the update about a third cheaper and learns alike (docs/training.md).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch

from darlei.config import PPOConfig
from darlei.rl.device import cpu_bfloat16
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
    """Mean KL(new || old) of diagonal Gaussians, summed over action dims (rl_games' policy_kl,
    whose +1e-5 guards are left out: here sigma is exp(log_std) and never 0)."""
    var_old, var = torch.exp(2 * log_std_old), torch.exp(2 * log_std)
    kl = log_std_old - log_std + (var + (mu_old - mu).square()) / (2 * var_old) - 0.5
    return kl.sum(-1).mean()


def value_targets(net: ActorCritic, values: torch.Tensor, returns: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The rollout's values and returns as the value head predicts them, in rl_games' order:
    the values enter the value statistics and are normalized, then the returns enter them and
    are normalized (both clamped to +-VALUE_CLIP). Without value normalization, unchanged."""
    if not net.normalize_value:
        return values, returns
    net.value_norm.update(values.unsqueeze(1))
    values_n = net.norm_value(values)
    net.value_norm.update(returns.unsqueeze(1))
    return values_n, net.norm_value(returns)


def per_sample(net: torch.nn.Module) -> bool:
    """Whether `net`'s log-std is one per sample (darlei/rl/limbs.py over a shared batch of
    bodies) rather than one vector for every sample."""
    return bool(getattr(net, "per_sample_std", False))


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
    epoch_kl: tuple[float, ...] = ()
    """Mean KL of each mini-epoch (each against the previous step on the same minibatch)."""


class PPO:
    """Owns the optimizer and the current learning rate of one actor-critic."""

    def __init__(self, net: ActorCritic, cfg: PPOConfig, device: torch.device) -> None:
        self.net, self.cfg, self.device = net, cfg, device
        self.lr = cfg.learning_rate
        self.opt = torch.optim.Adam(net.parameters(), lr=self.lr, eps=1e-8)
        self.amp = cfg.mixed_precision and device.type == "cuda"
        self.bf16 = cpu_bfloat16(cfg.cpu_bfloat16, device)
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp)
        self._log_std_old = None if per_sample(net) else net.log_std.detach().clone()

    @property
    def precision(self) -> str:
        """What the trunk computes in during the update (TrainResult.precision)."""
        return "float16" if self.amp else "bfloat16" if self.bf16 else "float32"

    def _autocast(self) -> contextlib.AbstractContextManager:
        if self.amp:
            return torch.autocast("cuda", dtype=torch.float16)
        return contextlib.nullcontext()

    def _forward(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The network on normalized observations; with cpu_bfloat16 the trunk runs under
        bfloat16 autocast and the heads get its output back in float32, so that the means and
        values the losses and the KL compare keep float32 resolution."""
        if not self.bf16:
            return self.net(obs_n)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            h = self.net.trunk(obs_n)
        return self.net.heads(h.float(), obs_n)

    def update(self, buf: RolloutBuffer) -> UpdateStats:
        """Mini-epochs of minibatch steps over the rollout in `buf` (GAE already computed)."""
        cfg, net = self.cfg, self.net
        n = buf.horizon * buf.num_envs

        def flat(x: torch.Tensor) -> torch.Tensor:  # (H, N, ...) -> (N * H, ...), env-major
            return x.transpose(0, 1).reshape(n, *x.shape[2:])

        obs = flat(buf.obs)
        if net.normalize_input:
            net.obs_norm.update(obs)
        obs_n = net.norm_obs(obs)
        actions = flat(buf.actions)
        neglogp_old = flat(buf.neglogp)
        values, returns = flat(buf.values), flat(buf.returns)
        adv = flat(buf.advantages)
        if cfg.normalize_advantage:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        values_n, returns_n = value_targets(net, values, returns)
        mb = min(cfg.minibatch_size, n)
        starts = range(0, n - mb + 1, mb)
        # the KL reference: the rollout's policy, then each minibatch's policy of its last step
        mu_ref = flat(buf.mu).clone()
        per_sample = buf.log_std is not None  # a shared batch of bodies: one log-std per sample
        log_std_ref = (flat(buf.log_std).clone() if per_sample
                       else self._log_std_old.float().expand(len(starts), -1).clone())
        sums = torch.zeros(5, dtype=torch.float64)
        epoch_kl: list[float] = []
        clip_v = cfg.clip_ratio if cfg.clip_value else None
        for _ in range(cfg.mini_epochs):
            kl_sum = 0.0
            for j, start in enumerate(starts):
                sl = slice(start, start + mb)
                with self._autocast():
                    mu, log_std, v = self._forward(obs_n[sl])
                    nlp = neg_log_prob(actions[sl], mu, log_std)
                    a_loss = actor_loss(neglogp_old[sl], nlp, adv[sl], cfg.clip_ratio)
                    c_loss = critic_loss(values_n[sl], v, returns_n[sl], clip_v)
                    b_loss = bounds_loss(mu, cfg.bounds_soft)
                    entropy = (log_std + 0.5 * 2.8378770664093453).sum(-1).mean() if \
                        per_sample else (log_std + 0.5 * 2.8378770664093453).sum()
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
                    mu_f, log_std_f = mu.detach().float(), log_std.detach().float()
                    ref = sl if per_sample else j
                    kl = gaussian_kl(mu_ref[sl], log_std_ref[ref], mu_f, log_std_f)
                    mu_ref[sl] = mu_f
                    log_std_ref[ref] = log_std_f
                    stats = torch.stack([a_loss.detach().float(), c_loss.detach().float(),
                                         b_loss.detach().float(), entropy.detach().float(), kl])
                kl_f = float(kl)
                kl_sum += kl_f
                self.lr = adapt_lr(self.lr, kl_f, cfg)
                for g in self.opt.param_groups:
                    g["lr"] = self.lr
                sums += stats.double().cpu()
            epoch_kl.append(kl_sum / max(len(starts), 1))
        s = (sums / max(len(starts) * cfg.mini_epochs, 1)).tolist()
        return UpdateStats(actor_loss=s[0], critic_loss=s[1], bounds_loss=s[2], entropy=s[3],
                           kl=s[4], lr=self.lr, sigma=self.sigma(),
                           epoch_kl=tuple(epoch_kl))

    def sigma(self) -> float:
        """The policy's mean standard deviation (over the joint slots for a shared batch)."""
        log_std = self.net.slot_log_std if per_sample(self.net) else self.net.log_std
        return float(log_std.detach().exp().mean())

    def begin_rollout(self) -> None:
        """Remember the state-independent log-sigma that the coming rollout is sampled with (a
        shared batch's are per sample: the rollout buffer keeps them)."""
        if not per_sample(self.net):
            self._log_std_old = self.net.log_std.detach().clone()
