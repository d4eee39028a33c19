"""Which torch device a training uses: 'auto' is CUDA when there is one."""

from __future__ import annotations

import torch

from darlei.errors import ConfigError


def resolve_device(device: str | None) -> torch.device:
    """'auto' (or None) is CUDA when available, else the CPU; other names are checked."""
    name = device or "auto"
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"unknown torch device {name!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} requested but CUDA is not available here")
    return dev
