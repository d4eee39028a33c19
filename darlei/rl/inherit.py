"""Warm starts: a child's policy built from its parent's trained one (`evolution.inherit`).

A mutation changes the observation and action sizes, so parent and child entries are matched by
name, never by position: an action by the joint its motor drives ("limbx/<id>", a stable limb
id), a joint's position, velocity and previous-action inputs by that joint, a foot's force and
torque inputs by the foot's body name ("limb/<id>"), the 12 inputs of the fixed block and a
world's inputs after the paper's (the height map of darlei/worlds, the same for every body) by
their place. What the child shares with its parent is copied (first-layer input columns, mean-head
rows, log-std entries, the input normaliser's mean and variance per column); the child's new
inputs get zero weights, so they change nothing at first, and its new actions keep the fresh
network's head row and log-std; the parent's dropped entries are left behind. The hidden layers,
the value head and the value normaliser are copied whole: they do not depend on the body's size.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import mujoco
import torch

from darlei.errors import CheckpointError, ConfigError, ModelError, one_line
from darlei.faults import reraise_machine
from darlei.tasks.observation import obs_dim
from darlei.worlds.registry import world_obs_size

Key = tuple[object, ...]
"""Name of one observation entry, e.g. ("qpos", "limbx/3") or ("force", "limb/5")."""

FIRST = "trunk.0.weight"
"""The first layer's weight (hidden, obs): the only weight whose columns are observations."""
_ACTION_ROWS = ("mu.weight", "mu.bias", "log_std")
_OBS_STATS = ("obs_norm.mean", "obs_norm.var")


@dataclass(frozen=True)
class Layout:
    """The names of a creature's observation entries and actions, in the task's order."""

    obs: tuple[Key, ...]
    actions: tuple[str, ...]


def _joint_name(model: mujoco.MjModel, j: int) -> str:
    return model.joint(j).name or f"joint{j}"


def layout(xml: str, full_foot_wrench: bool, world_inputs: int = 0) -> Layout:
    """The observation layout of darlei/tasks/observation.py for the creature in `xml`, plus
    `world_inputs` entries of the world (`darlei.worlds.registry.world_obs_size`).

    Motors in actuator order, named by the joint they drive; feet are the leaf bodies of the
    free-jointed root's tree in body order (as darlei/tasks/body.py finds them), unnamed bodies
    named "body<index>" as the task names them.
    """
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        reraise_machine(e, "compiling the MJCF")
        raise ModelError(f"MJCF does not compile: {one_line(e)}") from None
    free = int(mujoco.mjtJoint.mjJNT_FREE)
    roots = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if model.jnt_type[j] == free]
    if len(roots) != 1:
        raise ModelError("a warm start needs a creature with exactly one free-jointed root")
    root = roots[0]
    creature = [b for b in range(model.nbody) if model.body_rootid[b] == root]
    parents = {int(model.body_parentid[b]) for b in creature if b != root}
    feet = [model.body(b).name or f"body{b}" for b in creature if b not in parents and b != root]
    motors = tuple(_joint_name(model, int(model.actuator_trnid[a, 0])) for a in range(model.nu))
    keys: list[Key] = [("fixed", i) for i in range(12)]
    keys += [("qpos", m) for m in motors] + [("qvel", m) for m in motors]
    if full_foot_wrench:
        keys += [(kind, f, k) for f in feet for kind in ("force", "torque") for k in range(3)]
    else:
        keys += [(kind, f) for kind in ("force", "torque") for f in feet]
    keys += [("action", m) for m in motors]
    assert len(keys) == obs_dim(len(motors), len(feet), full_foot_wrench)
    keys += [("world", i) for i in range(world_inputs)]
    return Layout(tuple(keys), motors)


def matches(parent: tuple, child: tuple) -> tuple[list[int], list[int]]:
    """(child indices, parent indices) of the names both share, in the child's order."""
    where = {k: i for i, k in enumerate(parent)}
    pairs = [(i, where[k]) for i, k in enumerate(child) if k in where]
    return [c for c, _ in pairs], [p for _, p in pairs]


def inherit_state(fresh: Mapping[str, torch.Tensor], parent: Mapping[str, torch.Tensor],
                  parent_layout: Layout, child_layout: Layout,
                  count_cap: float | None = None) -> dict[str, torch.Tensor]:
    """The child's state dict: `fresh` (its newly initialised network) with what it shares with
    the `parent` state dict copied in (see the module docstring).

    The input normaliser's sample count is shared by all columns; `count_cap` bounds the copied
    count so that the child's own first batches move the statistics of its new columns (which
    start at mean 0, variance 1) as well as those of the shared ones.
    CheckpointError when the two networks differ in anything but the body's sizes.
    """
    if set(fresh) != set(parent):
        missing = sorted(set(fresh) - set(parent))
        extra = sorted(set(parent) - set(fresh))
        names = ", ".join([f"{k} only in the child's" for k in missing[:3]]
                          + [f"{k} only in the parent's" for k in extra[:3]])
        raise CheckpointError(f"the parent's policy has other layers than the child's: {names} "
                              "(ppo.hidden_sizes differ?)")
    out = {k: v.detach().clone() for k, v in fresh.items()}
    obs_c, obs_p = matches(parent_layout.obs, child_layout.obs)
    act_c, act_p = matches(parent_layout.actions, child_layout.actions)
    for name, value in parent.items():
        value = value.detach().to(out[name].dtype)
        if name == FIRST:
            if value.shape[0] != out[name].shape[0]:
                raise CheckpointError("the parent's first layer has another width than the "
                                      "child's (ppo.hidden_sizes differ?)")
            out[name].zero_()
            out[name][:, obs_c] = value[:, obs_p]
        elif name in _OBS_STATS:
            out[name][obs_c] = value[obs_p]
        elif name in _ACTION_ROWS:
            out[name][act_c] = value[act_p]
        elif value.shape != out[name].shape:
            raise CheckpointError(f"the parent's {name} has shape {tuple(value.shape)}, the "
                                  f"child's {tuple(out[name].shape)} (ppo settings differ?)")
        else:
            out[name] = value.clone()
    if count_cap is not None and "obs_norm.count" in out:
        out["obs_norm.count"] = out["obs_norm.count"].clamp(max=float(count_cap))
    return out


@dataclass(frozen=True)
class ParentPolicy:
    """A parent's trained policy as read from its checkpoint bytes."""

    state: dict[str, torch.Tensor]
    layout: Layout
    network: str = "mlp"
    """The parent's `ppo.network`."""


def read_parent(data: bytes, what: str = "the parent's checkpoint") -> ParentPolicy:
    """The policy in a checkpoint's bytes (`darlei.rl.checkpoint` format); CheckpointError,
    naming the bytes as `what`, if they are not one."""
    from darlei import config as cfg
    from darlei.rl.checkpoint import FORMAT, describe

    try:
        ck = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, KeyError, pickle.UnpicklingError, ValueError, OSError,
            zipfile.BadZipFile) as e:
        raise CheckpointError(f"{what} is unreadable ({describe(e)[:120]})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT or not isinstance(ck.get("model"),
                                                                                 dict):
        raise CheckpointError(f"{what} is not a darlei checkpoint")
    try:
        config = cfg.from_stored(ck["config"])
        task = config.task
        return ParentPolicy(dict(ck["model"]), layout(str(ck["xml"]), task.full_foot_wrench,
                                                      world_obs_size(task)), config.ppo.network)
    except (KeyError, TypeError, ConfigError, ModelError) as e:
        raise CheckpointError(f"{what} is unusable ({describe(e)[:120]})") from None


def warm_start(data: bytes, child_xml: str, full_foot_wrench: bool,
               count_cap: float | None = None, world_inputs: int = 0,
               network: str = "mlp", what: str = "the parent's checkpoint"
               ) -> Callable[[torch.nn.Module], dict]:
    """What `Runner(initial_state=...)` calls with the child's fresh network: its state with
    the parent's policy (checkpoint bytes `data`) mapped in.

    A body-agnostic network (`network`, e.g. limbs: darlei/rl/network_catalog.py) takes the
    parent's state whole, normaliser statistics included and uncapped: they are per token
    feature, the same quantities for every body, and the inherited weights expect them."""
    from darlei.registry import NETWORKS

    parent = read_parent(data, what)
    if parent.network != network:
        raise CheckpointError(f"{what} holds a {parent.network!r} network, this training a "
                              f"{network!r} one (ppo.network differs)")
    if NETWORKS.get(network).info.get("body_agnostic"):
        def whole(net: torch.nn.Module) -> dict:
            from darlei.rl.checkpoint import state_mismatch

            why = state_mismatch(net.state_dict(), parent.state)
            if why is not None:
                raise CheckpointError(f"{what} does not fit this network (ppo.{network} "
                                      f"settings differ?): {why}")
            return {k: v.detach().clone() for k, v in parent.state.items()}

        return whole
    child = layout(child_xml, full_foot_wrench, world_inputs)

    def initial_state(net: torch.nn.Module) -> dict:
        return inherit_state(net.state_dict(), parent.state, parent.layout, child, count_cap)

    return initial_state
