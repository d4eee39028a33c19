"""darlei's policy networks, registered in `darlei.registry.NETWORKS` (`ppo.network`).

A network entry builds the actor-critic a training learns: `build(obs_dim, act_dim, layouts,
ppo_config) -> module`, where `layouts` are the task's token layouts (darlei/tasks/tokens.py:
one per body of the batch) when the entry's info has `needs_layouts`, else (). The module has
the interface of darlei/rl/networks.py's `ActorCritic` (norm_obs, trunk, heads, forward, act,
log_std, the two normalisers). An entry whose info has `body_agnostic` keeps nothing of the body
in its state dict, so a policy trained on one body loads whole into the network of another
(inheritance across bodies, the population brain). This module imports no torch: configs
check names against it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from darlei.config.checks import Checks
from darlei.registry import NETWORKS, Entry

MIXER_NAMES = ("attention", "tree")
"""Values of `ppo.limbs.mixer` (darlei/rl/limbs.py)."""


@dataclass(frozen=True)
class LimbsConfig:
    """Knobs of the network over limb tokens, `ppo.limbs.<knob>` (docs/brain.md)."""

    mixer: str = "tree"
    """How the limb tokens exchange information: 'tree' (messages between tree neighbours) or
    'attention' (every token attends to every other); docs/brain.md measured both."""
    width: int = 32
    """Width of every token's embedding."""
    layers: int = 3
    """Mixing blocks (for 'tree': hops a message travels along the body)."""
    heads: int = 2
    """Attention heads ('attention' only; must divide width)."""
    ff_width: int = 64
    """Hidden width of each block's MLP."""
    whole_body: bool = False
    """'tree' only: each block also reads the mean of every token of the body, so information
    crosses the body in one hop (as a graph network's virtual node)."""
    max_joints: int = 2
    """Actuated joints a limb may have (a UNIMAL limb has 1 or 2; gymnasium's ant 0 or 1)."""
    max_limbs: int = 32
    """The most limbs (bodies below the torso) a body may have; a larger one is refused in one
    line before training (the network has no such limit itself; this bounds its cost)."""

    def __post_init__(self) -> None:
        c = Checks(self, "ppo.limbs")
        c.one_of("mixer", MIXER_NAMES)
        c.at_least(1, "width", "layers", "heads", "ff_width", "max_joints", "max_limbs")
        c.at_most(4096, "width", "ff_width")
        c.at_most(64, "layers", "heads", "max_joints")
        c.at_most(10_000, "max_limbs")
        if self.width % self.heads:
            c.fail("heads", f"a divisor of ppo.limbs.width ({self.width})", self.heads)


def _mlp(obs_dim: int, act_dim: int, layouts: Sequence[Any], ppo: Any) -> Any:
    from darlei.rl.networks import ActorCritic

    return ActorCritic(obs_dim, act_dim, ppo)


def _limbs(obs_dim: int, act_dim: int, layouts: Sequence[Any], ppo: Any) -> Any:
    from darlei.errors import ModelError
    from darlei.rl.limbs import LimbsActorCritic

    net = LimbsActorCritic(layouts, ppo, ppo.network_options)
    if (net.obs_dim, net.act_dim) != (obs_dim, act_dim):
        raise ModelError(f"the limb layout reads {net.obs_dim} observations and {net.act_dim} "
                         f"actions, the task has {obs_dim} and {act_dim}")
    return net


NETWORKS.add(Entry("mlp", _mlp, "the paper's MLP over the flat observation (ppo.hidden_sizes)"))
NETWORKS.add(Entry("limbs", _limbs, "one set of weights over limb tokens: takes any body, "
                   "bodies of several sizes in one batch", LimbsConfig,
                   info={"needs_layouts": True, "body_agnostic": True}))


def build_network(ppo: Any, obs_dim: int, act_dim: int, layouts: Sequence[Any] = ()) -> Any:
    """The actor-critic `ppo.network` names for a task of these sizes (and token layouts)."""
    return NETWORKS.get(ppo.network).build(obs_dim, act_dim, tuple(layouts), ppo)


def network_for(task: Any, ppo: Any) -> Any:
    """The actor-critic of `ppo` for `task`: a network over limbs asks the task for its bodies'
    token layouts (`task.token_layouts(max_joints, max_limbs)`, which darlei's locomotion task
    and its shared batches have); ConfigError in one line for a task without them."""
    from darlei.errors import ConfigError

    layouts: tuple[Any, ...] = ()
    if needs_layouts(ppo):
        make = getattr(task, "token_layouts", None)
        if make is None:
            raise ConfigError(f"ppo.network={ppo.network} needs a task that describes its "
                              "bodies' limbs (darlei's locomotion task does)")
        opts = ppo.network_options
        layouts = tuple(make(getattr(opts, "max_joints", 2), getattr(opts, "max_limbs", None)))
    return build_network(ppo, task.obs_dim, task.act_dim, layouts)


def needs_layouts(ppo: Any) -> bool:
    """Whether `ppo.network` reads token layouts of the task's bodies."""
    return bool(NETWORKS.get(ppo.network).info.get("needs_layouts"))


def body_agnostic(ppo: Any) -> bool:
    """Whether `ppo.network`'s weights fit every body (no inputs or outputs per body)."""
    return bool(NETWORKS.get(ppo.network).info.get("body_agnostic"))
