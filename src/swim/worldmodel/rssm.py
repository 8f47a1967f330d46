"""The recurrent state-space model (DreamerV2): a fused layer-normed GRU, a prior and a posterior.

State s_t = (h_t, z_t): h_t deterministic (``deter``), z_t stochastic (``stoch``; Gaussian, or
``stoch`` one-hot categoricals of ``classes`` in the discrete option). The feature is f = [h, z].

    h_t = GRU(h_{t-1}, MLP([z_{t-1}, a_{t-1}]))
    prior      p(z_t | h_t)           = head_prior(h_t)
    posterior  q(z_t | h_t, e_t)      = head_post([h_t, e_t])
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Iterator

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from swim.nn.linear import Linear, linear
from swim.worldmodel.config import WorldModelConfig


@dataclass
class RSSMState:
    """A batch of RSSM states; every field has the same leading shape ``(...)``.

    deter (..., deter); stoch (..., stoch_size), the sample (or mean/mode) used downstream;
    stats (..., 2*stoch) Gaussian [mean, std] or (..., stoch*classes) categorical logits.
    """

    deter: Tensor
    stoch: Tensor
    stats: Tensor

    @property
    def shape(self) -> torch.Size:
        return self.deter.shape[:-1]

    @property
    def feature(self) -> Tensor:
        """f = [deter, stoch], shape (..., feature_size)."""
        return torch.cat([self.deter, self.stoch], -1)

    def __getitem__(self, index: object) -> "RSSMState":
        return RSSMState(*(getattr(self, f.name)[index] for f in fields(self)))

    def map(self, fn) -> "RSSMState":  # type: ignore[no-untyped-def]
        return RSSMState(*(fn(getattr(self, f.name)) for f in fields(self)))

    def detach(self) -> "RSSMState":
        return self.map(Tensor.detach)

    def __iter__(self) -> Iterator[Tensor]:
        return iter((self.deter, self.stoch, self.stats))

    @staticmethod
    def stack(states: list["RSSMState"], dim: int) -> "RSSMState":
        return RSSMState(*(torch.stack([getattr(s, f.name) for s in states], dim) for f in fields(RSSMState)))

    def last(self, mask: Tensor) -> "RSSMState":
        """The last valid state of each sequence: ``mask`` (B, T) bool -> state of shape (B,)."""
        idx = mask.long().sum(1).clamp(min=1) - 1
        return self.map(lambda x: x[torch.arange(x.shape[0], device=x.device), idx])


class FusedGRU(nn.Module):
    """DreamerV2's GRU cell: one GEMM on [x, h] for all three gates, LayerNorm, update bias -1."""

    def __init__(self, inp: int, hidden: int, norm: bool = True) -> None:
        super().__init__()
        self.hidden = hidden
        self.linear = Linear(inp + hidden, 3 * hidden, bias=not norm)
        self.norm = nn.LayerNorm(3 * hidden) if norm else nn.Identity()

    def gates(self, pre: Tensor, h: Tensor) -> Tensor:
        """The new h from pre-activations ``pre`` (B, 3H) = linear([x, h])."""
        reset, cand, update = self.norm(pre).chunk(3, -1)
        reset = torch.sigmoid(reset)
        cand = torch.tanh(reset * cand)
        update = torch.sigmoid(update - 1.0)
        return update * cand + (1.0 - update) * h

    def forward(self, x: Tensor, h: Tensor) -> Tensor:
        """The new h (N, H) from x (N, inp) and h (N, H), or from one h (1, H) that every row of x shares
        (a rollout's common start state: the h part of the GEMM then runs on one row)."""
        if h.shape[:-1] == x.shape[:-1]:
            return self.gates(self.linear(torch.cat([x, h], -1)), h)
        w, inp = self.linear.weight, x.shape[-1]
        return self.gates(linear(x, w[:, :inp]) + linear(h, w[:, inp:], self.linear.bias), h)


class RSSM(nn.Module):
    """Prior/posterior transitions; all maths on one time step, loops in :meth:`observe` / :meth:`imagine`."""

    def __init__(self, cfg: WorldModelConfig, embed: int, action_dim: int = 9) -> None:
        super().__init__()
        self.cfg = cfg
        stoch, deter, hidden = cfg.stoch_size, cfg.deter, cfg.hidden
        stat_size = 2 * cfg.stoch if cfg.stoch_kind == "gaussian" else cfg.stoch * cfg.classes
        # the input projection is split into its z and a parts, so imagine() can project every action at once
        self.in_stoch = Linear(stoch, hidden)
        self.in_action = Linear(action_dim, hidden, bias=False)
        self.gru = FusedGRU(hidden, deter, cfg.gru_norm)
        self.prior_hidden = Linear(deter, hidden)
        self.prior_out = Linear(hidden, stat_size)
        # the posterior's hidden layer on [h, e], split likewise: the e part of every frame is one GEMM before
        # the time loop (per-step weight gradients of a 4096-wide input were ~15% of a training step)
        self.post_deter = Linear(deter, hidden, bias=False)
        self.post_embed = Linear(embed, hidden)
        self.post_out = Linear(hidden, stat_size)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):  # type: ignore[no-untyped-def]
        # checkpoints written before the posterior's layer was split hold one Linear on [h, e]: split it
        old = state_dict.pop(prefix + "post_hidden.weight", None)
        if old is not None:
            state_dict[prefix + "post_deter.weight"] = old[:, : self.cfg.deter]
            state_dict[prefix + "post_embed.weight"] = old[:, self.cfg.deter :]
            state_dict[prefix + "post_embed.bias"] = state_dict.pop(prefix + "post_hidden.bias")
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    # --- distributions -------------------------------------------------------------------------
    def _stats(self, raw: Tensor) -> Tensor:
        if self.cfg.stoch_kind == "gaussian":
            mean, std = raw.chunk(2, -1)
            return torch.cat([mean, F.softplus(std) + self.cfg.min_std], -1)
        return raw

    def _sample(self, stats: Tensor, noise: Tensor | None) -> Tensor:
        """z from stats. ``noise`` None: the mean (Gaussian) or mode (discrete); else the reparameterised
        sample, with standard-normal noise (..., stoch) or uniform noise (..., stoch*classes) for the
        discrete straight-through Gumbel sample."""
        if self.cfg.stoch_kind == "gaussian":
            mean, std = stats.chunk(2, -1)
            return mean if noise is None else mean + std * noise
        logits = stats.unflatten(-1, (self.cfg.stoch, self.cfg.classes))
        probs = logits.softmax(-1)
        if noise is None:
            idx = logits.argmax(-1)
        else:
            gumbel = -torch.log(-torch.log(noise.unflatten(-1, logits.shape[-2:]).clamp(1e-6, 1 - 1e-6)))
            idx = (logits + gumbel).argmax(-1)
        hard = F.one_hot(idx, self.cfg.classes).to(probs.dtype)
        return (hard + probs - probs.detach()).flatten(-2)

    def noise_shape(self) -> int:
        """Last dimension of the noise one sample needs."""
        return self.cfg.stoch if self.cfg.stoch_kind == "gaussian" else self.cfg.stoch * self.cfg.classes

    def draw_noise(self, shape: tuple[int, ...], generator: torch.Generator | None = None) -> Tensor:
        """Noise for :meth:`_sample` of leading shape ``shape`` (standard normal or uniform)."""
        full = (*shape, self.noise_shape())
        if self.cfg.stoch_kind == "gaussian":
            return torch.randn(full, generator=generator)
        return torch.rand(full, generator=generator)

    def kl(self, post: Tensor, prior: Tensor, balance: float) -> Tensor:
        """Balanced KL(post || prior), shape (...): ``balance`` trains the prior, 1-balance the posterior."""
        lhs = self._kl(post.detach(), prior)
        rhs = self._kl(post, prior.detach())
        return balance * lhs + (1.0 - balance) * rhs

    def _kl(self, p: Tensor, q: Tensor) -> Tensor:
        if self.cfg.stoch_kind == "gaussian":
            pm, ps = p.chunk(2, -1)
            qm, qs = q.chunk(2, -1)
            return (torch.log(qs / ps) + (ps**2 + (pm - qm) ** 2) / (2 * qs**2) - 0.5).sum(-1)
        shape = (self.cfg.stoch, self.cfg.classes)
        lp = p.unflatten(-1, shape).log_softmax(-1)
        lq = q.unflatten(-1, shape).log_softmax(-1)
        return (lp.exp() * (lp - lq)).sum((-1, -2))

    # --- one step -------------------------------------------------------------------------------
    def initial(self, batch: tuple[int, ...], device: torch.device | None = None, dtype: torch.dtype = torch.float32) -> RSSMState:
        """The zero state that every sequence starts from, leading shape ``batch``."""
        stat_size = self.prior_out.out_features
        z = lambda n: torch.zeros((*batch, n), device=device, dtype=dtype)  # noqa: E731
        return RSSMState(z(self.cfg.deter), z(self.cfg.stoch_size), z(stat_size))

    def prior_step(self, prev: RSSMState, action_proj: Tensor, noise: Tensor | None = None) -> RSSMState:
        """s_t ~ p(. | s_{t-1}, a_{t-1}); ``action_proj`` = in_action(a_{t-1}), shape (B, hidden). ``prev`` has
        leading shape (B,), or (1,) for one state shared by the B actions."""
        x = F.elu(self.in_stoch(prev.stoch) + action_proj)
        deter = self.gru(x, prev.deter)
        stats = self._stats(self.prior_out(F.elu(self.prior_hidden(deter))))
        return RSSMState(deter, self._sample(stats, noise), stats)

    def posterior(self, deter: Tensor, embed_proj: Tensor, noise: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(stoch, stats) of q(z_t | h_t, e_t); ``embed_proj`` = post_embed(e_t), shape (B, hidden)."""
        stats = self._stats(self.post_out(F.elu(self.post_deter(deter) + embed_proj)))
        return self._sample(stats, noise), stats
