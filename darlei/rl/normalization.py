"""Running mean/std normalizers for observations and values (rl_games' RunningMeanStd).

Statistics are merged per batch with the parallel-variance formula (Chan et al.), starting from
a tiny count so the first batch dominates (rl_games starts from a count of 1 with mean 0 and
variance 1: after a first batch of thousands of samples the difference is not measurable). They
are buffers, so they travel in the state dict and therefore in every checkpoint.
"""

from __future__ import annotations

import torch
from torch import nn


class RunningNorm(nn.Module):
    """Tracks the mean and variance of a stream of (B, dim) batches; normalizes with them."""

    def __init__(self, dim: int, clip: float | None = None, eps: float = 1e-5) -> None:
        super().__init__()
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the statistics of the batch `x` (B, dim) into the running ones."""
        x = x.reshape(-1, self.mean.numel()).double()
        n = x.shape[0]
        if n == 0:
            return
        b_mean = x.mean(0)
        b_var = x.var(0, unbiased=False)
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta.square() * self.count * n / total
        self.mean.add_(delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / sqrt(var + eps), clamped to +-clip when a clip is set."""
        y = (x - self.mean.to(x.dtype)) / torch.sqrt(self.var.to(x.dtype) + self.eps)
        return y.clamp(-self.clip, self.clip) if self.clip is not None else y

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        """The inverse of `normalize`; `y` is clamped to +-clip first when a clip is set (as
        rl_games does, so a value head that strays far out of range is bounded)."""
        if self.clip is not None:
            y = y.clamp(-self.clip, self.clip)
        return y * torch.sqrt(self.var.to(y.dtype) + self.eps) + self.mean.to(y.dtype)
