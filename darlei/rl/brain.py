"""The population brain's arithmetic: its first version, and a training merged back into it.

A brain run (evolution.brain=shared, docs/brain.md) keeps one policy of a body-agnostic network
(ppo.network=limbs) for the whole population. Every child starts from the version current when
it is submitted and fine-tunes it on its own body; what it learned flows back as a step towards
its trained weights, applied to the version current when it finishes:

    brain <- brain + rate x (child's trained state - the version it started from)

Reptile's update, run asynchronously: with rate 1 and one worker the brain is simply the last
child's policy (sequential fine-tuning), a smaller rate averages the directions many bodies
pull in. Every weight takes that step, but the exploration noise of a brain with
evolution.brain_exploration=fresh, which stays version 0's. The normalisers' running statistics
(mean, variance, count: per token feature, the same quantities for every body) do not: a step
of a variance can turn it negative. The samples the child added to them are recovered exactly
from its and its start's statistics and merged into the brain's with weight rate x their
number, so the brain's statistics are those of every sample its children saw. Versions are
checkpoints (darlei/rl/checkpoint.py) of the body last merged, so `darlei play` drives that
body and `darlei train BODY --init` warm-starts any other from one.
"""

from __future__ import annotations

import io
from typing import Any

import torch

from darlei import config as cfg
from darlei.errors import CheckpointError
from darlei.rl.checkpoint import FORMAT, checkpoint_bytes, describe
from darlei.seeding import derive_seed


def fresh_brain(config: cfg.RunConfig, xml: str) -> bytes:
    """Version 0: the network `config.ppo` builds, initialised from the run's seed alone (any
    body gives the same weights: the network keeps nothing of the body), as checkpoint bytes
    for the body in `xml`."""
    from darlei.rl.network_catalog import build_network
    from darlei.tasks.tokens import layout_from_xml
    from darlei.worlds.registry import world_obs_size

    opts = config.ppo.network_options
    layout = layout_from_xml(xml, config.task.full_foot_wrench, world_obs_size(config.task),
                             getattr(opts, "max_joints", 2))  # any size: the weights are alike
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(derive_seed(config.seed, "brain", "init"))
        net = build_network(config.ppo, layout.obs_dim, layout.act_dim, (layout,))
    return checkpoint_bytes(net.state_dict(), config, xml, obs_dim=layout.obs_dim,
                            act_dim=layout.act_dim, env_steps=0, seed=config.seed,
                            extra={"brain_version": 0})


def read_state(data: bytes, what: str) -> dict[str, Any]:
    """The checkpoint dict in `data`; CheckpointError naming `what` if it is not one."""
    try:
        ck = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many kinds for a damaged file
        raise CheckpointError(f"{what} is unreadable ({describe(e)[:120]})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT or not isinstance(
            ck.get("model"), dict):
        raise CheckpointError(f"{what} is not a darlei checkpoint")
    return ck


def exploration_names(state: dict[str, Any]) -> list[str]:
    """The exploration parameters of a policy's state dict: its log standard deviations (every
    network of darlei/rl/network_catalog.py names them `...log_std`)."""
    return sorted(name for name in state if name.endswith("log_std"))


def with_exploration_of(data: bytes, source: bytes) -> bytes:
    """The checkpoint `data` with the exploration parameters of `source` (a brain version with
    version 0's noise: what a child of evolution.brain_exploration=fresh starts from)."""
    d, s = read_state(data, "the checkpoint"), read_state(source, "the exploration's source")
    model = dict(d["model"])
    for name in exploration_names(model):
        model[name] = s["model"][name].clone()
    return checkpoint_bytes(model, cfg.from_stored(d["config"]), str(d["xml"]),
                            obs_dim=int(d["obs_dim"]), act_dim=int(d["act_dim"]),
                            env_steps=int(d.get("env_steps", 0)), seed=int(d["seed"]),
                            extra=d.get("extra") or {})


def merge(base: bytes, start: bytes, child: bytes, rate: float, version: int,
          keep_exploration: bool = False) -> bytes:
    """Version `version`: `base` (the current version) plus `rate` x (`child`, a training's
    checkpoint, minus `start`, the version it started from), for the child's body; with
    `keep_exploration` the exploration parameters stay the base's (a 'fresh' brain)."""
    b, s, c = (read_state(data, what) for data, what in (
        (base, "the current brain version"), (start, "the brain version the child started "
                                              "from"), (child, "the child's checkpoint")))
    names = set(b["model"])
    if names != set(s["model"]) or names != set(c["model"]):
        raise CheckpointError("the child's network has other parameters than the brain's "
                              "(ppo settings differ?)")
    keep = set(exploration_names(b["model"])) if keep_exploration else set()
    out: dict[str, torch.Tensor] = {}
    for name, value in b["model"].items():
        sv, cv = s["model"][name], c["model"][name]
        if value.shape != sv.shape or value.shape != cv.shape:
            raise CheckpointError(f"the child's {name} has shape {tuple(cv.shape)}, the brain's "
                                  f"{tuple(value.shape)}")
        if value.is_floating_point() and name not in keep:
            out[name] = value + rate * (cv.to(value.dtype) - sv.to(value.dtype))
        else:
            out[name] = value.clone()
    for prefix in _statistics(out):
        merged = merge_statistics(*(tuple(m[f"{prefix}{k}"] for k in _STATS)
                                    for m in (b["model"], s["model"], c["model"])), rate)
        out.update({f"{prefix}{k}": v for k, v in zip(_STATS, merged, strict=True)})
    config = cfg.from_stored(b["config"])
    steps = int(b.get("env_steps", 0)) + int(c.get("env_steps", 0))
    return checkpoint_bytes(out, config, str(c["xml"]), obs_dim=int(c["obs_dim"]),
                            act_dim=int(c["act_dim"]), env_steps=steps, seed=int(b["seed"]),
                            extra={"brain_version": version})


_STATS = ("mean", "var", "count")
Stats = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def _statistics(state: dict[str, torch.Tensor]) -> list[str]:
    """The prefixes of the running statistics in a state dict ('obs_norm.limb.', ...)."""
    prefixes = {name[: -len("count")] for name in state if name.endswith("count")}
    return sorted(p for p in prefixes if all(f"{p}{k}" in state for k in _STATS))


def merge_statistics(base: Stats, start: Stats, child: Stats, rate: float) -> Stats:
    """Running (mean, variance, count) of `base` with the samples `child` added to `start`
    merged in at weight `rate` (per feature; the counts may be one scalar or per feature)."""
    (mb, vb, nb), (ms, vs, ns), (mc, vc, nc) = (
        tuple(t.double() for t in x) for x in (base, start, child))
    n = (nc - ns).clamp_min(0.0)
    safe = n.clamp_min(1e-12)
    mean_new = (nc * mc - ns * ms) / safe
    var_new = ((nc * (vc + mc.square()) - ns * (vs + ms.square())) / safe
               - mean_new.square()).clamp_min(0.0)
    w = rate * n
    total = nb + w
    delta = mean_new - mb
    mean = mb + delta * w / total
    var = (vb * nb + var_new * w + delta.square() * nb * w / total) / total
    seen = n > 0
    return (torch.where(seen, mean, mb).to(base[0].dtype),
            torch.where(seen, var, vb).to(base[1].dtype),
            (nb + w).to(base[2].dtype))
