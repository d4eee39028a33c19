"""Checkpoints: the policy with its normalizer statistics, the config and the MJCF text.

A checkpoint is a plain dict of tensors, numbers, strings and lists, written with `torch.save`
and read with `torch.load(weights_only=True)`, so loading never runs pickled code. It holds what
`darlei play` and `darlei render` need to rebuild the task and the policy without other files.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from darlei import config as cfg
from darlei.errors import CheckpointError, ConfigError, one_line
from darlei.io import write_atomic

FORMAT = "darlei-ppo-checkpoint"
VERSION = 1
_KEYS = ("format", "version", "model", "config", "obs_dim", "act_dim", "xml", "env_steps", "seed")
MAX_DIM = 100_000
"""Largest observation or action size a checkpoint may declare (a creature has under 100)."""


def save_checkpoint(path: Path, net: torch.nn.Module, config: cfg.RunConfig, xml: str, *,
                    env_steps: int, seed: int, extra: dict[str, Any] | None = None) -> Path:
    """Write the checkpoint atomically (temporary file, then rename) and return its path.

    It is serialised in memory first: torch's own file writer reports a full disk as a
    RuntimeError, Python's file writes report it as the OSError (ENOSPC) it is."""
    data = checkpoint_bytes(net.state_dict(), config, xml, obs_dim=net.obs_dim,
                            act_dim=net.act_dim, env_steps=env_steps, seed=seed, extra=extra)
    return write_atomic(Path(path), lambda tmp: tmp.write_bytes(data))


def checkpoint_bytes(state: dict[str, torch.Tensor], config: cfg.RunConfig, xml: str, *,
                     obs_dim: int, act_dim: int, env_steps: int, seed: int,
                     extra: dict[str, Any] | None = None) -> bytes:
    """A checkpoint of the network state `state` as bytes (what `save_checkpoint` writes; the
    population brain's versions are these too, darlei/rl/brain.py)."""
    data = {
        "format": FORMAT, "version": VERSION,
        "model": {k: v.detach().cpu().clone() for k, v in state.items()},
        "config": cfg.to_dict(config), "obs_dim": int(obs_dim), "act_dim": int(act_dim),
        "xml": xml, "env_steps": int(env_steps), "seed": int(seed), "extra": extra or {},
    }
    buffer = io.BytesIO()
    torch.save(data, buffer)
    return bytes(buffer.getbuffer())


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The checkpoint's dict; CheckpointError if it is missing, truncated or foreign."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    with path.open("rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":  # torch.save writes a zip archive
        raise CheckpointError(f"{path} is not a darlei checkpoint (foreign file: not a torch zip)")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"checkpoint {path} is truncated (its zip directory is missing)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, KeyError, pickle.UnpicklingError, ValueError, OSError,
            zipfile.BadZipFile) as e:
        raise CheckpointError(f"checkpoint {path} is truncated or corrupt "
                              f"({describe(e)[:120]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a darlei checkpoint (foreign file)")
    if data.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {path} has version {data.get('version')!r}, "
                              f"this darlei reads version {VERSION}")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    _check_types(path, data)
    return data


def _check_types(path: Path, data: dict[str, Any]) -> None:
    """Every field of the right type and range, so a hand-edited or foreign-made checkpoint
    fails here with the field's name instead of later inside torch or MuJoCo."""
    def bad(key: str, want: str) -> CheckpointError:
        shown = repr(data[key])
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        return CheckpointError(f"checkpoint {path}: {key} must be {want}, got {shown}")

    for key, low in (("obs_dim", 1), ("act_dim", 1), ("env_steps", 0), ("seed", 0)):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise bad(key, f"an integer >= {low}")
    if data["obs_dim"] > MAX_DIM or data["act_dim"] > MAX_DIM:
        key = "obs_dim" if data["obs_dim"] > MAX_DIM else "act_dim"
        raise bad(key, f"at most {MAX_DIM}")
    if not isinstance(data["xml"], str):
        raise bad("xml", "MJCF text")
    if not isinstance(data["config"], dict):
        raise bad("config", "a mapping (the run's config)")
    model = data["model"]
    if not isinstance(model, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in model.items()):
        raise bad("model", "a mapping of parameter names to tensors")
    if not isinstance(data.get("extra", {}), dict):
        raise bad("extra", "a mapping")


def load_policy(path: Path, *, obs_dim: int | None = None, act_dim: int | None = None,
                device: str | torch.device = "cpu") -> tuple[torch.nn.Module, cfg.RunConfig, dict]:
    """(network with its normalizers, the run config, the raw dict) from a checkpoint.

    With `obs_dim`/`act_dim` given (from the task it will drive), a checkpoint of another
    creature raises CheckpointError instead of failing later on a shape error.
    """
    data = read_checkpoint(path)
    for name, want in (("obs_dim", obs_dim), ("act_dim", act_dim)):
        if want is not None and data[name] != want:
            raise CheckpointError(f"checkpoint {path} has {name} {data[name]}, the task has {want}"
                                  " (a checkpoint of another creature?)")
    try:
        config = cfg.from_stored(data["config"])
    except ConfigError as e:
        raise CheckpointError(f"checkpoint {path} holds a config this darlei cannot read: {e}") from None
    net = _network(path, data, config)
    why = state_mismatch(net.state_dict(), data["model"])
    if why is not None:
        raise CheckpointError(f"checkpoint {path} does not match the network its config "
                              f"builds (ppo.hidden_sizes?): {why}")
    try:
        net.load_state_dict(data["model"])
    except (RuntimeError, KeyError, TypeError) as e:
        raise CheckpointError(f"checkpoint {path} does not match its network: "
                              f"{describe(e)[:160]}") from None
    return net.to(device), config, data


def _network(path: Path, data: dict[str, Any], config: cfg.RunConfig) -> torch.nn.Module:
    """The fresh network the checkpoint's config builds for its creature (a network over limbs
    reads the creature's limbs off the checkpoint's MJCF)."""
    from darlei.errors import ModelError
    from darlei.rl.network_catalog import build_network, needs_layouts

    layouts = ()
    try:
        if needs_layouts(config.ppo):
            from darlei.tasks.tokens import layout_from_xml
            from darlei.worlds.registry import world_obs_size

            opts = config.ppo.network_options
            layouts = (layout_from_xml(data["xml"], config.task.full_foot_wrench,
                                       world_obs_size(config.task),
                                       getattr(opts, "max_joints", 2),
                                       getattr(opts, "max_limbs", None)),)
        return build_network(config.ppo, int(data["obs_dim"]), int(data["act_dim"]), layouts)
    except (ConfigError, ModelError) as e:
        raise CheckpointError(f"checkpoint {path}: its network cannot be built: {e}") from None


def state_mismatch(want: dict[str, torch.Tensor], got: dict[str, torch.Tensor],
                   shown: int = 3) -> str | None:
    """What differs between the state dict a network has (`want`) and one read from a file
    (`got`): the parameters missing from the file, those it has in excess, and the shapes
    that differ, a few of each by name; None when they fit."""
    groups = (
        ("missing ", [k for k in want if k not in got]),
        ("not in the network: ", [k for k in got if k not in want]),
        ("", [f"{k} is {_shape(got[k])} in the file, {_shape(want[k])} in the network"
              for k in want if k in got and tuple(got[k].shape) != tuple(want[k].shape)]),
    )
    parts = [prefix + ", ".join(names[:shown])
             + (f" and {len(names) - shown} more" if len(names) > shown else "")
             for prefix, names in groups if names]
    return "; ".join(parts) if parts else None


def _shape(t: torch.Tensor) -> str:
    return "x".join(str(n) for n in t.shape) or "a scalar"


def describe(e: BaseException) -> str:
    """An exception as one line that says something even when its message is empty or is only
    a key (torch and pickle raise both)."""
    if isinstance(e, KeyError) and e.args:
        return f"no {e.args[0]!r} in it"
    text = one_line(e, "")
    return f"{type(e).__name__}: {text}" if text else type(e).__name__
