"""The ELBO's terms as pure functions of per-frame values and masks.

Every term is a *sum* over the valid frames divided by a denominator: by default the number of valid
frames, but a trainer may pass the count over all DDP ranks (divided by the world size) so that the
gradient averaged over ranks equals the single-process gradient on the combined batch.
"""

from __future__ import annotations

import torch
from torch import Tensor


def masked_mean(values: Tensor, mask: Tensor, denominator: Tensor | float | None = None) -> Tensor:
    """sum(values[mask]) / denominator; values and mask (B, T); the denominator defaults to mask.sum()."""
    assert values.shape == mask.shape, (values.shape, mask.shape)
    total = torch.where(mask, values, torch.zeros((), dtype=values.dtype, device=values.device)).sum()
    if denominator is None:
        denominator = mask.sum()
    return total / torch.as_tensor(denominator, dtype=total.dtype, device=total.device).clamp(min=1)


def image_nll(pred: Tensor, target: Tensor) -> Tensor:
    """Unit-variance Gaussian negative log-likelihood (up to a constant) per image: (N, 3, H, W) -> (N,)."""
    return 0.5 * (pred.float() - target.float()).square().sum((1, 2, 3))


def free_kl(kl: Tensor, free_nats: float) -> Tensor:
    """Per-step free nats: max(kl, free_nats), elementwise (so that the term is additive over frames)."""
    return kl.clamp(min=free_nats)


def reward_nll(pred: Tensor, target: Tensor) -> Tensor:
    """Unit-variance Gaussian NLL of the reward head, elementwise."""
    return 0.5 * (pred.float() - target.float()).square()
