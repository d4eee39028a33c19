"""Which torch device a training uses ('auto' is CUDA when there is one), and in what precision
the update runs there."""

from __future__ import annotations

import functools
import platform
from pathlib import Path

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


def native_bfloat16() -> bool:
    """Whether this CPU multiplies bfloat16 matrices in hardware (AMX tiles): there autocast to
    bfloat16 halves the cost of the trunk's matrix products; elsewhere they would be emulated.
    Asked through torch's own CPU probe (private, hence the guard)."""
    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
    try:
        return bool(probe()) if probe is not None else False
    except RuntimeError:
        return False


def cpu_bfloat16(mode: str, device: torch.device) -> bool:
    """Whether the update's trunk runs in bfloat16: `ppo.cpu_bfloat16` resolved for `device`
    (never on CUDA, which has its own mixed precision)."""
    if device.type != "cpu" or mode == "off":
        return False
    return mode == "on" or native_bfloat16()


def processor(device: torch.device) -> str:
    """The kind of chip a training computes on, as its maker names it (e.g. 'AMD EPYC 7B13',
    'NVIDIA H100 80GB HBM3'): float32 results differ between CPU kinds, so a run's fitness is
    reproducible only on the same kind (TrainResult.processor records it)."""
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return cpu_name()


@functools.cache
def cpu_name() -> str:
    """This machine's CPU model (/proc/cpuinfo on Linux, else what the platform says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return " ".join(value.split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"
