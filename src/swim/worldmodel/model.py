"""The world model W: encoder, RSSM, image decoder and reward head, with the verbs planners use.

Conventions (shapes): a batch of B sequences of T frames; frame t is observed after action t-1.

* images  (B, T, 3, H, W): uint8 0..255 or float 0..1 (channels first, H = W = image_size)
* actions (B, T-1, 9): hybrid actions (:mod:`swim.actions`), raw units; normalised inside
* mask    (B, T) bool: valid frames, padding at the end (a sequence of length L has mask[:L] True)
* features (..., F), F = deter + stoch (650 for the paper)

No method changes its inputs.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Iterator

import torch
from torch import Tensor, nn

from swim import actions as A
from swim.errors import SwimError
from swim.nn.linear import Linear
from swim.nn.precision import autocast, dtype as precision_dtype
from swim.worldmodel import losses as L
from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.conv import ConvDecoder, ConvEncoder
from swim.worldmodel.nvae import NVAEDecoder, NVAEEncoder
from swim.worldmodel.rssm import RSSM, RSSMState


class WorldModelInputError(SwimError, ValueError):
    """Input tensors of the wrong shape, dtype or content; the message names the argument and the fix."""




def _imagine_step(rssm: RSSM, state: RSSMState, action_proj: Tensor, noise: Tensor | None) -> tuple[RSSMState, Tensor]:
    """One step of :meth:`WorldModel.imagine`, the unit :meth:`WorldModel.compile_imagine` compiles: the prior
    step of ``rssm`` and the new state's feature (N, F) in float32."""
    state = rssm.prior_step(state, action_proj, noise)
    return state, state.feature.float()


class WorldModel(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.encoder == "conv":
            self.encoder: nn.Module = ConvEncoder(cfg)
            self.decoder: nn.Module = ConvDecoder(cfg)
        else:
            self.encoder = NVAEEncoder(cfg)
            self.decoder = NVAEDecoder(cfg)
        self.rssm = RSSM(cfg, self.encoder.out_size, cfg.action_features)
        layers: list[nn.Module] = []
        width = cfg.reward_input_size
        for _ in range(cfg.reward_layers):
            layers += [Linear(width, cfg.reward_hidden), nn.ELU()]
            width = cfg.reward_hidden
        self.reward_head = nn.Sequential(*layers, Linear(width, 1))
        self.register_buffer("action_offset", torch.tensor(cfg.action_offset, dtype=torch.float32), persistent=False)
        self.register_buffer("action_scale", torch.tensor(cfg.action_scale, dtype=torch.float32), persistent=False)
        self._compiled: dict[str, Any] = {}  # see compile_imagine()
        self._rssm_copies: dict[torch.dtype, tuple[tuple[tuple[int, int], ...], RSSM]] = {}

    @property
    def device(self) -> torch.device:
        return self.action_scale.device

    # --- input checks and conversions ----------------------------------------------------------
    def preprocess(self, images: Tensor, name: str = "images") -> Tensor:
        """uint8 0..255 or float 0..1 images, channels first (..., 3, H, W) or last (..., H, W, 3)
        -> float32 (..., 3, H, W) in [-0.5, 0.5] (a new tensor)."""
        if not isinstance(images, Tensor):
            raise WorldModelInputError(f"{name}: expected a torch.Tensor, got {type(images).__name__}")
        s = self.cfg.image_size
        if images.ndim >= 3 and tuple(images.shape[-3:]) == (s, s, 3):
            images = images.movedim(-1, -3)
        if images.ndim < 3 or tuple(images.shape[-3:]) != (3, s, s):
            raise WorldModelInputError(
                f"{name}: shape {tuple(images.shape)}, expected (..., 3, {s}, {s}) or (..., {s}, {s}, 3); resize with "
                f"swim.worldmodel.data.to_model_images(frames, {s}) or train a model with image_size={images.shape[-2]}"
            )
        if images.dtype == torch.uint8:
            return images.to(self.device, torch.float32) / 255.0 - 0.5
        if not images.is_floating_point():
            raise WorldModelInputError(f"{name}: dtype {images.dtype}; give uint8 (0..255) or float (0..1) images")
        if not torch.isfinite(images).all():
            raise WorldModelInputError(f"{name}: holds NaN or inf; check the frames (and the decoder that made them)")
        return images.to(self.device, torch.float32) - 0.5

    def normalise_actions(self, actions: Tensor, name: str = "actions") -> Tensor:
        """Raw (..., 9) actions -> the normalised vectors (..., cfg.action_features) the RSSM sees: the 9
        entries affinely normalised, then (``action_fourier``) the Fourier features of mode-0 pixels."""
        if not isinstance(actions, Tensor) or actions.shape[-1:] != (A.DIM,):
            shape = tuple(actions.shape) if isinstance(actions, Tensor) else type(actions).__name__
            raise WorldModelInputError(f"{name}: shape {shape}, expected (..., {A.DIM}) hybrid actions (swim.actions)")
        actions = actions.to(self.device, torch.float32)
        if not torch.isfinite(actions).all():
            raise WorldModelInputError(f"{name}: holds NaN or inf")
        out = (actions - self.action_offset) / self.action_scale
        k = self.cfg.action_fourier
        if k == 0:
            return out
        freq = math.pi * 2.0 ** torch.arange(k, device=actions.device, dtype=torch.float32)
        angles = actions[..., A.PIXEL, None] * freq  # (..., 2, k): u and v
        pixel = (actions[..., A.MODE] == A.MODE_AFFORDANCE).float()  # Cartesian actions have no pixel
        return torch.cat([out, torch.cat([angles.sin(), angles.cos()], -1).flatten(-2) * pixel], -1)

    def _check_sequence(self, images: Tensor, actions: Tensor, mask: Tensor | None) -> Tensor:
        if images.ndim != 5:
            raise WorldModelInputError(f"images: shape {tuple(images.shape)}, expected (B, T, 3, H, W)")
        B, T = images.shape[:2]
        if actions.ndim != 3 or tuple(actions.shape[:2]) != (B, T - 1):
            raise WorldModelInputError(
                f"actions: shape {tuple(actions.shape)}, expected (B, T-1, 9) = ({B}, {T - 1}, 9) for {T} frames"
            )
        if mask is None:
            return torch.ones(B, T, dtype=torch.bool, device=self.device)
        if tuple(mask.shape) != (B, T):
            raise WorldModelInputError(f"mask: shape {tuple(mask.shape)}, expected (B, T) = ({B}, {T})")
        mask = mask.to(self.device, torch.bool)
        if not mask[:, 0].all():
            raise WorldModelInputError("mask: every sequence needs a valid first frame (mask[:, 0] all True)")
        if (mask[:, 1:] & ~mask[:, :-1]).any():
            raise WorldModelInputError("mask: padding must come at the end of a sequence (True... then False...)")
        return mask

    # --- encoding and filtering -----------------------------------------------------------------
    def embed(self, images: Tensor, mask: Tensor) -> Tensor:
        """Preprocessed images (B, T, 3, H, W) -> embeddings (B, T, E); padded frames are not encoded (zeros)."""
        B, T = mask.shape
        e = self.encoder(images[mask])
        full = torch.zeros(B, T, e.shape[-1], dtype=e.dtype, device=e.device)
        return full.index_put((mask,), e)

    def filter(self, embed: Tensor, actions: Tensor, noise: Tensor | None = None) -> tuple[RSSMState, RSSMState]:
        """Posterior and prior states (B, T) from embeddings (B, T, E) and normalised actions (B, T-1, 9).

        ``noise`` (B, T, n) samples the posterior (training); None uses its mean (filtering)."""
        B, T = embed.shape[:2]
        proj = self.rssm.in_action(actions)  # every action projected in one GEMM
        proj = torch.cat([torch.zeros_like(proj[:, :1]).expand(B, 1, -1), proj], 1) if T > 1 else torch.zeros(
            B, 1, self.cfg.hidden, dtype=embed.dtype, device=embed.device)
        embed_proj = self.rssm.post_embed(embed)  # every frame's share of the posterior in one GEMM
        state = self.rssm.initial((B,), embed.device)
        posts, priors = [], []
        for t in range(T):
            prior = self.rssm.prior_step(state, proj[:, t], None)
            stoch, stats = self.rssm.posterior(prior.deter, embed_proj[:, t], None if noise is None else noise[:, t])
            state = RSSMState(prior.deter, stoch, stats)
            posts.append(state)
            priors.append(prior)
        return RSSMState.stack(posts, 1), RSSMState.stack(priors, 1)

    def observe(self, images: Tensor, actions: Tensor, mask: Tensor | None = None, *,
                precision: str = "float32") -> RSSMState:
        """Posterior filtering: images (B, T, 3, H, W), actions (B, T-1, 9), mask (B, T) -> states (B, T).

        Uses the posterior mean (no sampling). The state after the last valid frame of each sequence
        is ``states.last(mask)`` (shape (B,)), the start state of :meth:`imagine`."""
        mask = self._check_sequence(images, actions, mask)
        x = self.preprocess(images)
        a = self.normalise_actions(actions)
        with torch.inference_mode(), autocast(precision, self.device):
            post, _ = self.filter(self.embed(x, mask), a)
        return post.map(lambda t: t.float().clone())

    def features(self, images: Tensor, *, precision: str = "float32") -> Tensor:
        """Goal features: the posterior feature of single images from the initial state.

        images (N, 3, H, W) -> (N, F)."""
        if images.ndim != 4:
            raise WorldModelInputError(f"images: shape {tuple(images.shape)}, expected (N, 3, H, W)")
        x = images[:, None]
        return self.observe(x, torch.zeros(x.shape[0], 0, A.DIM), precision=precision).feature[:, 0]

    def reward(self, features: Tensor, goal: Tensor | None = None) -> Tensor:
        """Reward head: features (..., F) and, for a goal-conditioned head (``cfg.reward_goal``), the goal's
        features (F,) or (..., F) as :meth:`features` gives them -> rewards (...)."""
        if features.shape[-1] != self.cfg.feature_size:
            raise WorldModelInputError(f"features: last dim {features.shape[-1]}, expected {self.cfg.feature_size}")
        with torch.inference_mode():
            x = self.reward_input(features.to(self.device, torch.float32), goal)
            return self._compiled.get("reward", self.reward_head)(x).squeeze(-1)

    def reward_input(self, features: Tensor, goal: Tensor | None) -> Tensor:
        """The head's input (..., cfg.reward_input_size): features (..., F), with the stochastic part of the
        goal's features (F,) or (..., F) appended when the head is goal-conditioned."""
        if not self.cfg.reward_goal:
            return features
        if goal is None:
            raise WorldModelInputError("goal: this W's reward head is goal-conditioned (reward_goal = true); pass the "
                                       "goal image's features (WorldModel.features) with the features")
        if goal.shape[-1] != self.cfg.feature_size:
            raise WorldModelInputError(f"goal: last dim {goal.shape[-1]}, expected {self.cfg.feature_size}")
        stoch = goal[..., self.cfg.deter:].to(features.device, features.dtype)
        return torch.cat([features, stoch.expand(*features.shape[:-1], stoch.shape[-1])], -1)

    def decode(self, features: Tensor) -> Tensor:
        """Mean images of features (..., F) -> (..., 3, H, W) float in 0..1."""
        with torch.inference_mode():
            flat = features.reshape(-1, features.shape[-1]).to(self.device, torch.float32)
            img = self.decoder(flat) + 0.5
            return img.clamp(0, 1).reshape(*features.shape[:-1], *img.shape[1:])

    # --- imagination (the planner's inner loop) -------------------------------------------------
    def imagine(self, state: RSSMState, action_seqs: Tensor, *, precision: str | None = None,
                sample: bool = False, generator: torch.Generator | None = None) -> Tensor:
        """Prior rollouts from ONE state under many action sequences.

        state: leading shape () or (1,) (e.g. ``observe(...).last(mask)[i]``), or (1, T) as
        ``observe`` returns for one sequence (its last frame is the start); action_seqs (N, H, 9)
        -> features (N, H, F) after each action, float32. The prior mean (discrete: mode) is used
        unless ``sample``. ``precision='bfloat16'`` runs on bf16 copies of the weights (AMX GEMMs),
        'float32' matches the training-time prior to float rounding; None follows the caller's
        autocast (bf16 inside ``torch.autocast('cpu', torch.bfloat16)``, else float32)."""
        if action_seqs.ndim != 3:
            raise WorldModelInputError(f"action_seqs: shape {tuple(action_seqs.shape)}, expected (N, H, 9)")
        if state.deter.ndim == 3 and state.shape[0] == 1:
            state = state[0, -1]
        if state.shape not in (torch.Size([]), torch.Size([1])):
            raise WorldModelInputError(
                f"state: leading shape {tuple(state.shape)}, expected (), (1,) or (1, T): one start state")
        if precision is None:
            ambient = torch.is_autocast_enabled(self.device.type) and torch.get_autocast_dtype(self.device.type) == torch.bfloat16
            precision = "bfloat16" if ambient else "float32"
        try:
            dtype = precision_dtype(precision, self.device)
        except ValueError as exc:
            raise WorldModelInputError(str(exc)) from exc
        N, H, _ = action_seqs.shape
        a = self.normalise_actions(action_seqs, "action_seqs")
        noise = self.rssm.draw_noise((H, N), generator).to(self.device) if sample else None
        rssm = self._rssm_in(dtype)
        with torch.inference_mode():
            proj = rssm.in_action(a.transpose(0, 1).to(dtype))  # (H, N, hidden): every action in one GEMM
            state = state.map(lambda x: x.reshape(1, -1).to(dtype))  # one row, shared by the first step's N actions
            feats = []
            for t in range(H):
                step = self._compiled.get("step", _imagine_step) if t else _imagine_step  # t = 0 (one row): eager
                state, f = step(rssm, state, proj[t], None if noise is None else noise[t].to(dtype))
                feats.append(f)
            return torch.stack(feats, 1)

    def compile_imagine(self, enable: bool = True) -> "WorldModel":
        """Run :meth:`imagine`'s per-step elementwise work (input ELU, LayerNorm, GRU gates, head ELU,
        feature writes) and :meth:`reward`'s MLP as kernels that torch.compile (inductor, a C++ compiler on
        CPU) fuses around the GEMMs.

        The first call per (dtype, shape) compiles (tens of seconds on 2 cores; inductor
        caches the code on disk, so later processes start in seconds). Results equal the eager path
        to float rounding. Returns ``self``."""
        self._compiled = {"step": torch.compile(_imagine_step, dynamic=False),
                          "reward": torch.compile(self.reward_head, dynamic=False)} if enable else {}
        return self

    def _rssm_in(self, dtype: torch.dtype) -> RSSM:
        """The RSSM with its parameters in ``dtype``: the module itself in its own dtype, else a copy (bf16 GEMMs
        without casting every weight at every step), cached until a parameter changes."""
        params = list(self.rssm.parameters())
        if params[0].dtype == dtype:
            return self.rssm
        key = tuple((id(p), p._version) for p in params)
        cached = self._rssm_copies.get(dtype)
        if cached is None or cached[0] != key:
            with torch.no_grad():
                cached = (key, copy.deepcopy(self.rssm).requires_grad_(False).to(dtype))
            self._rssm_copies[dtype] = cached
        return cached[1]

    # --- training --------------------------------------------------------------------------------
    def forward(self, batch: dict[str, Tensor], noise: Tensor | None, train: TrainConfig,
                denominators: dict[str, Tensor] | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """The ELBO. batch: images (B, T, 3, H, W), actions (B, T-1, 9), mask (B, T), and optionally
        reward (B, T) with reward_mask (B, T). noise (B, T, n) samples the posterior (None: its mean).
        denominators: per-term counts ("image", "kl", "reward", "open_kl", "open_reward") replacing this batch's own:
        the whole batch's, when it is split across DDP ranks or into micro-batches (the terms then add up to its loss).

        Returns (total loss, metrics with keys ``loss/image``, ``loss/kl``, ``loss/reward``, ...)."""
        mask = self._check_sequence(batch["images"], batch["actions"], batch.get("mask"))
        x = self.preprocess(batch["images"])
        a = self.normalise_actions(batch["actions"])
        den = denominators or {}
        # bf16 only where it pays: the convolutions. The RSSM's GEMMs have 16-80 rows per step, too few for
        # AMX to beat the bf16 casts and packing (the whole step measured slower under bf16 there)
        with autocast(train.precision, self.device):
            embed = self.embed(x, mask).float()
        post, prior = self.filter(embed, a, noise)
        feat = post.feature
        with autocast(train.precision, self.device):
            recon = self.decoder(feat[mask])
        goal = self._goal_features(batch, train)
        reward_pred = self.reward_head(self.reward_input(feat, goal)).squeeze(-1)
        image = L.image_nll(recon, x[mask])
        image_per = torch.zeros(mask.shape, dtype=image.dtype, device=image.device).index_put((mask,), image)
        kl = self.rssm.kl(post.stats.float(), prior.stats.float(), train.kl_balance)
        terms = {
            "image": L.masked_mean(image_per, mask, den.get("image")),
            "kl": L.masked_mean(L.free_kl(kl, train.free_nats), mask, den.get("kl")),
        }
        first = torch.zeros_like(mask)
        first[:, 0] = mask[:, 0]
        # the first frame's KL is against the fixed prior of the zero state: the information the posterior
        # takes from the image, which grows as reconstruction improves; the later frames' KL measures how
        # well the prior predicts through the actions, which is what pre-training should lower
        metrics = {"kl_raw": L.masked_mean(kl, mask).detach(), "kl_first": L.masked_mean(kl, first).detach(),
                   "kl_transition": L.masked_mean(kl, mask & ~first).detach(),
                   "image_mse": (L.masked_mean(image_per, mask) * 2 / x[0, 0].numel()).detach()}
        if "reward" in batch:
            rmask = mask & batch["reward_mask"].to(self.device, torch.bool)
            rew = L.reward_nll(reward_pred, batch["reward"].to(self.device))
            terms["reward"] = L.masked_mean(rew, rmask, den.get("reward"))
        else:
            terms["reward"] = reward_pred.sum() * 0.0  # keeps every parameter in the graph (DDP)
        total = (train.image_scale * terms["image"] + train.kl_scale * terms["kl"]
                 + train.reward_scale * terms["reward"])
        if train.open_loop_scale > 0:
            open_terms = self._open_loop_terms(post, a, mask, batch, train, goal, den)
            terms.update(open_terms)
            total = total + train.open_loop_scale * sum(open_terms.values())
        metrics.update({f"loss/{k}": v.detach() for k, v in terms.items()})
        metrics["loss/total"] = total.detach()
        return total, metrics

    def _goal_features(self, batch: dict[str, Tensor], train: TrainConfig) -> Tensor | None:
        """The goal features (B, 1, F) of a goal-conditioned head, in the graph (as :meth:`features` computes
        them): from ``batch["goal"]`` (B, 3, H, W), or zeros where the batch has no reward to train."""
        if not self.cfg.reward_goal:
            return None
        B = batch["images"].shape[0]
        if "reward" not in batch:
            return torch.zeros(B, 1, self.cfg.feature_size, device=self.device)
        if "goal" not in batch:
            raise WorldModelInputError("batch: rewards without goal images, but this W's reward head is goal-conditioned "
                                       "(reward_goal = true); give each sequence its goal image (reward labels with goals)")
        g = self.preprocess(batch["goal"], "goal")[:, None]
        ones = torch.ones(B, 1, dtype=torch.bool, device=self.device)
        with autocast(train.precision, self.device):
            embed = self.embed(g, ones).float()
        post, _ = self.filter(embed, self.normalise_actions(torch.zeros(B, 0, A.DIM, device=self.device)))
        return post.feature

    def _open_loop_terms(self, post: RSSMState, actions: Tensor, mask: Tensor, batch: dict[str, Tensor],
                         train: TrainConfig, goal: Tensor | None, den: dict[str, Tensor]) -> dict[str, Tensor]:
        """``open_kl``: KL(posterior_t || prior_t) for t >= 1 with the prior rolled open-loop (means) from the
        first frame's posterior, the posterior held fixed; ``open_reward``: the reward head on those imagined
        features against the labels (what the planner scores)."""
        B, T = mask.shape
        if T < 2:
            zero = post.deter.sum() * 0.0
            return {"open_kl": zero, "open_reward": zero}
        proj = self.rssm.in_action(actions)
        state = post[:, 0]
        stats, feats = [], []
        for t in range(1, T):
            state = self.rssm.prior_step(state, proj[:, t - 1], None)
            stats.append(state.stats)
            feats.append(state.feature)
        stats, feats = torch.stack(stats, 1), torch.stack(feats, 1)
        later = mask[:, 1:]
        kl = self.rssm._kl(post.stats[:, 1:].detach().float(), stats.float())
        terms = {"open_kl": L.masked_mean(L.free_kl(kl, train.free_nats), later, den.get("open_kl"))}
        if "reward" in batch:
            rmask = later & batch["reward_mask"][:, 1:].to(self.device, torch.bool)
            rew = L.reward_nll(self.reward_head(self.reward_input(feats, goal)).squeeze(-1),
                               batch["reward"][:, 1:].to(self.device))
            terms["open_reward"] = train.reward_scale * L.masked_mean(rew, rmask, den.get("open_reward"))
        else:
            terms["open_reward"] = feats.sum() * 0.0
        return terms

    def parameter_groups(self) -> Iterator[tuple[str, nn.Module]]:
        yield from (("encoder", self.encoder), ("decoder", self.decoder), ("rssm", self.rssm), ("reward", self.reward_head))
