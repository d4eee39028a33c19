"""The actor-critic of rl_games' `continuous_a2c_logstd` with a shared trunk (the Ant settings).

One MLP trunk feeds a linear mean head and a linear value head; the policy's log standard
deviation is a learned vector that does not depend on the state. Weights keep PyTorch's default
initialisation and every bias starts at zero (rl_games' `default` initializer zeroes the biases
of all its Linear layers). The input normalizer and the value normalizer are submodules, so one
state dict holds everything a checkpoint needs.
"""

from __future__ import annotations

import torch
from torch import nn

from darlei.config import PPOConfig
from darlei.errors import ConfigError
from darlei.rl.normalization import RunningNorm

ACTIVATIONS: dict[str, type[nn.Module]] = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}

VALUE_CLIP = 5.0
"""Normalized values and returns are clamped to +-5, and so is the value head's output before it
is denormalized (rl_games' RunningMeanStd, where the bound is fixed)."""


class PolicyModule(nn.Module):
    """What every actor-critic here shares around its own network: the normalisers' use and
    acting (the subclass sets obs_norm, value_norm, normalize_input and normalize_value)."""

    def norm_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Observations as the network sees them (normalized and clamped when configured)."""
        return self.obs_norm.normalize(obs) if self.normalize_input else obs

    def denorm_value(self, v: torch.Tensor) -> torch.Tensor:
        """Values in reward units (scaled rewards) from the value head's normalized output
        (clamped to +-VALUE_CLIP first when values are normalized)."""
        if not self.normalize_value:
            return v
        return self.value_norm.denormalize(v.unsqueeze(-1)).squeeze(-1)

    def norm_value(self, v: torch.Tensor) -> torch.Tensor:
        """Values as the value head predicts them (normalized and clamped when configured)."""
        return self.value_norm.normalize(v.unsqueeze(-1)).squeeze(-1) if self.normalize_value else v

    @torch.inference_mode()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Actions for raw observations, clamped to [-1, 1]: the mean without a generator,
        a sample drawn from `generator` with one."""
        mu, log_std, _ = self(self.norm_obs(obs))
        if generator is not None:
            noise = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
            mu = mu + noise * log_std.exp()
        return mu.clamp(-1.0, 1.0)


class ActorCritic(PolicyModule):
    """Shared-trunk Gaussian policy and value function with built-in normalizers."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: PPOConfig) -> None:
        super().__init__()
        if cfg.activation not in ACTIVATIONS:
            raise ConfigError(f"ppo.activation {cfg.activation!r} is not one of "
                              f"{', '.join(ACTIVATIONS)}")
        if not cfg.hidden_sizes:
            raise ConfigError("ppo.hidden_sizes must list at least one layer width")
        self.obs_dim, self.act_dim = obs_dim, act_dim
        layers: list[nn.Module] = []
        width = obs_dim
        for h in cfg.hidden_sizes:
            layers += [nn.Linear(width, h), ACTIVATIONS[cfg.activation]()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.mu = nn.Linear(width, act_dim)
        self.value = nn.Linear(width, 1)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(cfg.init_log_std)))
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.zeros_(m.bias)
        self.normalize_input = cfg.normalize_input
        self.normalize_value = cfg.normalize_value
        self.per_sample_std = False
        """The log-std is one vector for every sample (darlei/rl/limbs.py's shared batches
        have one per sample)."""
        self.obs_norm = RunningNorm(obs_dim, clip=cfg.obs_clip)
        self.value_norm = RunningNorm(1, clip=VALUE_CLIP)

    def forward(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu, log_std, value) of already normalized observations; value is normalized too."""
        return self.heads(self.trunk(obs_n))

    def heads(self, h: torch.Tensor, obs_n: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu, log_std, value) of the trunk's output `h` (`obs_n`, the trunk's input, is for
        networks whose heads need it: darlei/rl/limbs.py)."""
        return self.mu(h), self.log_std, self.value(h).squeeze(-1)

def neg_log_prob(a: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """-log N(a; mu, exp(log_std)) summed over action dims, (B,)."""
    z = (a - mu) * torch.exp(-log_std)
    return 0.5 * (z * z).sum(-1) + log_std.sum(-1) + 0.5 * a.shape[-1] * 1.8378770664093453
