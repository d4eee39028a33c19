"""An actor-critic over limb tokens (`ppo.network=limbs`): one set of weights for every body.

The MLP of darlei/rl/networks.py reads a flat observation whose columns mean something else for
every body, so its weights belong to one body. This network reads the tokens of
darlei/tasks/tokens.py instead (the torso's, and one per limb: its joints' positions,
velocities and previous actions, a foot's contact, and the limb's static description), embeds
them with one linear map per token kind, mixes them with `layers` residual blocks whose weights
are shared by all limbs, and reads each limb's joint actions off its own token (one head per
joint slot) and the value off the torso token beside the mean of the limbs'. Nothing in its
state dict depends on the body, so its weights train on one body and load into any other,
which is what a population brain (`evolution.brain=shared`) and inheritance across bodies need.

Two mixers, `ppo.limbs.mixer` (docs/brain.md measures both):

- `attention`: every token attends to every other (multi-head self-attention, pre-LayerNorm),
  MetaMorph's choice; the tree enters only through the static features;
- `tree`: each token adds an MLP of itself and the mean of its tree neighbours (parent and
  children), as Shared Modular Policies pass messages along the body; information crosses the
  body in `layers` hops.

Several bodies share one batch (`MultiBodyTask`, darlei/tasks/multi.py): their observations are
padded to the widest and carry the body's index in their last column; tokens and actions beyond
a body's own are masked, their means are 0 and their log-std 0 with no gradient, so they add
exactly nothing to PPO's ratios, KL and losses. Observation statistics are kept per token
feature (the same for every body), counting only features a body has.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from darlei.config import PPOConfig
from darlei.errors import ConfigError, ModelError
from darlei.rl.networks import ACTIVATIONS, VALUE_CLIP, PolicyModule
from darlei.rl.normalization import RunningNorm
from darlei.tasks.tokens import TORSO_STATIC, TokenLayout, limb_dynamic, limb_static


class MaskedNorm(nn.Module):
    """Running mean and variance per feature of (M, D) rows where only some entries exist:
    each feature counts its own samples (a foot's force only on feet, a second joint only on
    limbs with two)."""

    def __init__(self, dim: int, clip: float | None, eps: float = 1e-5) -> None:
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.full((dim,), 1e-4, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor, present: torch.Tensor) -> None:
        """Merge the present entries of `x` (M, D) (`present`: (M, D) bool) into the statistics."""
        x, m = x.double(), present.double()
        n = m.sum(0)
        seen = n > 0
        if not bool(seen.any()):
            return
        safe = n.clamp_min(1.0)
        b_mean = (x * m).sum(0) / safe
        b_var = ((x - b_mean).square() * m).sum(0) / safe
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta.square() * self.count * n / total
        self.mean.copy_(torch.where(seen, self.mean + delta * n / total, self.mean))
        self.var.copy_(torch.where(seen, m2 / total, self.var))
        self.count.copy_(total)


class TokenNorm(nn.Module):
    """The observation normaliser of the limbs network: running statistics of the torso
    token's dynamic features and of the limb tokens' (per feature, shared by all limbs), applied
    to the flat observation column by column (each column is one token feature)."""

    def __init__(self, net: LimbsActorCritic, torso_dim: int, limb_dim: int,
                 clip: float | None) -> None:
        super().__init__()
        self._net = [net]  # not a submodule: the network owns this module, not the other way
        self.torso = RunningNorm(torso_dim, clip=clip)
        self.limb = MaskedNorm(limb_dim, clip=clip)

    @torch.no_grad()
    def update(self, obs: torch.Tensor) -> None:
        """Merge a batch of flat observations (N, obs_dim) into the statistics."""
        net = self._net[0]
        torso, limbs, present = net.gather_dynamic(obs)
        self.torso.update(torso)
        self.limb.update(limbs.reshape(-1, limbs.shape[-1]),
                         present.reshape(-1, present.shape[-1]))

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """The flat observation normalised per column with its token feature's statistics
        (the body-index column of a shared batch passes through)."""
        net = self._net[0]
        mean = torch.cat([self.torso.mean, self.limb.mean, self.torso.mean.new_zeros(1)])
        var = torch.cat([self.torso.var, self.limb.var, self.torso.var.new_ones(1)])
        feat = net.column_features(obs)  # (O,) or (N, O) indices into mean/var
        m, v = mean.to(obs.dtype)[feat], var.to(obs.dtype)[feat]
        y = (obs - m) / torch.sqrt(v + self.torso.eps)
        if self.torso.clip is not None:
            y = y.clamp(-self.torso.clip, self.torso.clip)
        if net.multi:  # the body-index column passes through
            y = torch.cat([y[:, :-1], obs[:, -1:]], dim=1)
        return y


class AttentionBlock(nn.Module):
    """Pre-LayerNorm multi-head self-attention and a feed-forward layer, both residual."""

    def __init__(self, width: int, heads: int, ff: int, activation: type[nn.Module]) -> None:
        super().__init__()
        self.heads = heads
        self.ln1, self.ln2 = nn.LayerNorm(width), nn.LayerNorm(width)
        self.qkv = nn.Linear(width, 3 * width)
        self.out = nn.Linear(width, width)
        self.ff = nn.Sequential(nn.Linear(width, ff), activation(), nn.Linear(ff, width))

    def forward(self, h: torch.Tensor, keys: torch.Tensor | None,
                neighbours: torch.Tensor | None) -> torch.Tensor:
        n, t, d = h.shape
        q, k, v = self.qkv(self.ln1(h)).view(n, t, 3, self.heads, d // self.heads).unbind(2)
        a = F.scaled_dot_product_attention(q.transpose(1, 2), k.transpose(1, 2),
                                           v.transpose(1, 2), attn_mask=keys)
        h = h + self.out(a.transpose(1, 2).reshape(n, t, d))
        return h + self.ff(self.ln2(h))


class TreeBlock(nn.Module):
    """A message along the body tree: each token adds an MLP of itself and the mean of its
    neighbours (parent and children), and with `whole` the mean of every token of its body (a
    message that crosses the body in one hop, as a graph network's virtual node)."""

    def __init__(self, width: int, heads: int, ff: int, activation: type[nn.Module],
                 whole: bool = False) -> None:
        super().__init__()
        self.whole = whole
        self.ln = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear((3 if whole else 2) * width, ff), activation(),
                                 nn.Linear(ff, width))

    def forward(self, h: torch.Tensor, keys: torch.Tensor | None,
                neighbours: torch.Tensor | None) -> torch.Tensor:
        x = self.ln(h)
        assert neighbours is not None
        parts = [x, torch.matmul(neighbours, x)]
        if self.whole:
            if keys is None:
                mean = x.mean(1, keepdim=True)
            else:  # a shared batch: the body's own tokens only
                m = keys[:, 0, 0, :].unsqueeze(-1).to(x.dtype)
                mean = (x * m).sum(1, keepdim=True) / m.sum(1, keepdim=True)
            parts.append(mean.expand_as(x))
        return h + self.mlp(torch.cat(parts, dim=-1))


MIXERS: dict[str, type[nn.Module]] = {"attention": AttentionBlock, "tree": TreeBlock}


class LimbsActorCritic(PolicyModule):
    """The limb-token actor-critic; see the module docstring. `layouts`: one body's, or several
    for a shared batch (whose observations end in the body's index)."""

    def __init__(self, layouts: Sequence[TokenLayout], cfg: PPOConfig, options: object) -> None:
        super().__init__()
        if not layouts:
            raise ConfigError("a network over limbs needs at least one body")
        o = options
        if cfg.activation not in ACTIVATIONS:
            raise ConfigError(f"ppo.activation {cfg.activation!r} is not one of "
                              f"{', '.join(ACTIVATIONS)}")
        if o.mixer not in MIXERS:
            raise ConfigError(f"ppo.limbs.mixer must be one of {', '.join(MIXERS)}, got {o.mixer!r}")
        first = layouts[0]
        j, full = first.max_joints, first.limb_cols.shape[1] != limb_dynamic(first.max_joints, False)
        for lay in layouts:
            if lay.max_joints != j or lay.torso_dynamic != first.torso_dynamic or \
                    lay.limb_cols.shape[1] != first.limb_cols.shape[1]:
                raise ModelError("bodies of one batch must share the joint slots, the foot "
                                 "wrench and the world's inputs")
        self.layouts = tuple(layouts)
        self.multi = len(layouts) > 1
        self.max_joints = j
        self.obs_dim = max(lay.obs_dim for lay in layouts) + (1 if self.multi else 0)
        self.act_dim = max(lay.act_dim for lay in layouts)
        td, ld = first.torso_dynamic, limb_dynamic(j, full)
        self.torso_dim, self.limb_dim = td, ld
        width = o.width
        act = ACTIVATIONS[cfg.activation]
        self.torso_embed = nn.Linear(td + TORSO_STATIC, width)
        self.limb_embed = nn.Linear(ld + limb_static(j), width)
        extra = {"whole": o.whole_body} if o.mixer == "tree" else {}
        self.blocks = nn.ModuleList(MIXERS[o.mixer](width, o.heads, o.ff_width, act, **extra)
                                    for _ in range(o.layers))
        self.ln_out = nn.LayerNorm(width)
        self.mu = nn.Linear(width, j)
        self.value = nn.Linear(2 * width, 1)
        self.slot_log_std = nn.Parameter(torch.full((j,), float(cfg.init_log_std)))
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.zeros_(m.bias)
        self.normalize_input = cfg.normalize_input
        self.normalize_value = cfg.normalize_value
        self.obs_norm = TokenNorm(self, td, ld, cfg.obs_clip)
        self.value_norm = RunningNorm(1, clip=VALUE_CLIP)
        self._register_layouts()

    # ---- the bodies' layouts as (non-persistent) index buffers ------------------------------

    def _register_layouts(self) -> None:
        lays, j = self.layouts, self.max_joints
        b, lmax = len(lays), max(lay.num_limbs for lay in lays)
        o = self.obs_dim - (1 if self.multi else 0)  # index o: the zero column of the padding
        td, ld, ls = self.torso_dim, self.limb_dim, limb_static(j)
        torso_cols = np.zeros((b, td), np.int64)
        limb_cols = np.full((b, lmax, ld), o, np.int64)
        static = np.zeros((b, lmax, ls), np.float32)
        torso_static = np.zeros((b, TORSO_STATIC), np.float32)
        limb_mask = np.zeros((b, lmax), bool)
        act_index = np.full((b, self.act_dim), lmax * j, np.int64)  # past the end: a zero
        act_mask = np.zeros((b, self.act_dim), bool)
        feat = np.full((b, o + 1), td + ld, np.int64)  # column -> token feature (td+ld: none)
        neighbours = np.zeros((b, 1 + lmax, 1 + lmax), np.float32)
        for i, lay in enumerate(lays):
            n = lay.num_limbs
            torso_cols[i] = lay.torso_cols
            cols = np.where(lay.limb_cols < 0, o, lay.limb_cols)
            limb_cols[i, :n] = cols
            static[i, :n] = lay.limb_static
            torso_static[i] = lay.torso_static
            limb_mask[i, :n] = True
            act_index[i, :lay.act_dim] = lay.act_slot
            act_mask[i, :lay.act_dim] = True
            feat[i, lay.torso_cols] = np.arange(td)
            for f in range(ld):
                present = lay.limb_cols[:, f] >= 0
                feat[i, lay.limb_cols[present, f]] = td + f
            adj = np.zeros((1 + n, 1 + n), np.float32)
            for limb, parent in enumerate(lay.parent):
                adj[limb + 1, parent] = adj[parent, limb + 1] = 1.0
            deg = adj.sum(1, keepdims=True)
            neighbours[i, :1 + n, :1 + n] = adj / np.maximum(deg, 1.0)
        buffers = {"torso_cols": torso_cols, "limb_cols": limb_cols, "static": static,
                   "torso_static": torso_static, "limb_mask": limb_mask,
                   "act_index": act_index, "act_mask": act_mask, "feat": feat[:, :o],
                   "neighbours": neighbours,
                   "slot_of_action": np.where(act_mask, act_index % j, 0)}
        for name, value in buffers.items():
            self.register_buffer(f"_{name}", torch.as_tensor(value), persistent=False)

    def _body(self, obs: torch.Tensor) -> torch.Tensor | None:
        """Each row's body index (a shared batch), or None for one body."""
        return obs[:, -1].round().long() if self.multi else None

    def column_features(self, obs: torch.Tensor) -> torch.Tensor:
        """The token feature each observation column is: (O,) for one body, (N, O) for a
        shared batch (the body-index column included, as 'none')."""
        if not self.multi:
            return self._feat[0]
        none = self._feat.new_full((obs.shape[0], 1), self.torso_dim + self.limb_dim)
        return torch.cat([self._feat[self._body(obs)], none], dim=1)

    def gather_dynamic(self, obs: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(torso features (N, td), limb features (N, L, ld), which limb features exist) of flat
        observations; absent features are 0."""
        body = self._body(obs)
        flat = obs[:, :-1] if self.multi else obs
        padded = F.pad(flat, (0, 1))
        o = padded.shape[1] - 1
        if body is None:
            torso = flat[:, self._torso_cols[0]]
            limbs = padded[:, self._limb_cols[0]]
            present = (self._limb_cols[0] != o).unsqueeze(0).expand_as(limbs)
            return torso, limbs, present
        n = obs.shape[0]
        tc, lc = self._torso_cols[body], self._limb_cols[body]
        torso = torch.gather(flat, 1, tc)
        limbs = torch.gather(padded, 1, lc.view(n, -1)).view(lc.shape)
        return torso, limbs, lc != o

    # ---- the network ------------------------------------------------------------------------

    def trunk(self, obs_n: torch.Tensor) -> torch.Tensor:
        """(N, 1 + L, width) token embeddings after the mixer, of normalised observations."""
        body = self._body(obs_n)
        torso, limbs, present = self.gather_dynamic(obs_n)
        limbs = limbs * present
        td, ld = self.torso_dim, self.limb_dim
        wt, wl = self.torso_embed.weight, self.limb_embed.weight
        # the static features' share of each embedding, once per body rather than per row
        t_fixed = F.linear(self._torso_static, wt[:, td:], self.torso_embed.bias)  # (B, width)
        l_fixed = F.linear(self._static, wl[:, ld:], self.limb_embed.bias)  # (B, L, width)
        if body is None:
            t_fixed, l_fixed, keys, neigh = t_fixed[0], l_fixed[0], None, self._neighbours[0]
        else:
            t_fixed, l_fixed = t_fixed[body], l_fixed[body]
            mask = torch.cat([self._limb_mask.new_ones(len(body), 1), self._limb_mask[body]], 1)
            keys, neigh = mask[:, None, None, :], self._neighbours[body]
        h = torch.cat([(F.linear(torso, wt[:, :td]) + t_fixed)[:, None],
                       F.linear(limbs, wl[:, :ld]) + l_fixed], dim=1)
        for block in self.blocks:
            h = block(h, keys, neigh)
        return self.ln_out(h)

    def heads(self, h: torch.Tensor, obs_n: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu, log_std, value) of the trunk's tokens `h` of `obs_n` (which says each row's body
        in a shared batch): each limb's joint means from its own token, the value from the torso
        token and the mean of the limbs'."""
        n = h.shape[0]
        mu_slots = F.pad(self.mu(h[:, 1:]).reshape(n, -1), (0, 1))  # (N, L*J + 1), last 0
        if not self.multi:
            mu = mu_slots[:, self._act_index[0]]
            pooled = h[:, 1:].mean(1)
            log_std = self.slot_log_std[self._slot_of_action[0]]
        else:
            if obs_n is None:
                raise ConfigError("a shared batch's heads need the observations (their bodies)")
            body = self._body(obs_n)
            mu = torch.gather(mu_slots, 1, self._act_index[body])
            mask = self._limb_mask[body].unsqueeze(-1).to(h.dtype)
            pooled = (h[:, 1:] * mask).sum(1) / mask.sum(1).clamp_min(1.0)
            am = self._act_mask[body]
            log_std = torch.where(am, self.slot_log_std[self._slot_of_action[body]],
                                  torch.zeros((), dtype=self.slot_log_std.dtype))
        value = self.value(torch.cat([h[:, 0], pooled], dim=1)).squeeze(-1)
        return mu, log_std, value

    def forward(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu, log_std, value) of normalised observations; value is normalised too. log_std is
        (A,) for one body, (N, A) for a shared batch."""
        return self.heads(self.trunk(obs_n), obs_n)

    @property
    def log_std(self) -> torch.Tensor:
        """The actions' log standard deviations of one body (A,), as the MLP's."""
        if self.multi:
            raise ConfigError("a shared batch's log-std differs per body: read forward()'s")
        return self.slot_log_std[self._slot_of_action[0]]

    @property
    def per_sample_std(self) -> bool:
        """Whether forward's log_std is per sample (a shared batch of several bodies)."""
        return self.multi
