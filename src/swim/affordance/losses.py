"""Losses of G as a dict of named terms, combined once with the config's scales.

Shapes: B images, K predicted keypoints, P (padded) contact labels with a mask, W waypoints,
heatmaps h x w. All coordinates normalised (u, v) in 0..1.
"""

from __future__ import annotations

import torch
from torch import Tensor

from swim.affordance.config import AffordanceTrainConfig
from swim.affordance.model import Encoded


def chamfer(keypoints: Tensor, contacts: Tensor, mask: Tensor) -> Tensor:
    """(B,) symmetric chamfer distance: keypoint -> nearest contact, and contact -> nearest keypoint, averaged.

    keypoints (B, K, 2), contacts (B, P, 2), mask (B, P) bool (at least one True per row).
    """
    assert keypoints.ndim == 3 and contacts.ndim == 3 and mask.shape == contacts.shape[:2]
    d = torch.linalg.vector_norm(keypoints[:, :, None] - contacts[:, None], dim=-1)  # (B, K, P)
    big = torch.finfo(d.dtype).max
    to_contact = d.masked_fill(~mask[:, None], big).amin(dim=2).mean(dim=1)
    to_keypoint = (d.amin(dim=1) * mask).sum(dim=1) / mask.sum(dim=1)
    return 0.5 * (to_contact + to_keypoint)


def contact_target(contacts: Tensor, mask: Tensor, h: int, w: int, sigma: float) -> Tensor:
    """(B, h, w) distribution: a normalised mixture of Gaussians (std ``sigma``, image fractions) at the contacts."""
    us = (torch.arange(w, device=contacts.device, dtype=torch.float32) + 0.5) / w
    vs = (torch.arange(h, device=contacts.device, dtype=torch.float32) + 0.5) / h
    du = (us[None, None, None, :] - contacts[..., 0, None, None]) ** 2  # (B, P, 1, w)
    dv = (vs[None, None, :, None] - contacts[..., 1, None, None]) ** 2  # (B, P, h, 1)
    g = torch.exp(-(du + dv) / (2 * sigma**2)) * mask[..., None, None]
    g = g.sum(dim=1)
    return g / g.sum(dim=(1, 2), keepdim=True).clamp_min(1e-12)


def heatmap_kl(enc: Encoded, contacts: Tensor, mask: Tensor, sigma: float) -> Tensor:
    """(B,) KL(target || mixture), mixture = sum_k w_k heatmap_k: the likelihood of the contacts under G's heatmaps."""
    B, K, h, w = enc.log_heatmaps.shape
    log_mix = torch.logsumexp(enc.log_weights[:, :, None, None] + enc.log_heatmaps, dim=1)  # (B, h, w)
    target = contact_target(contacts, mask, h, w, sigma)
    entropy = -(target * target.clamp_min(1e-30).log()).sum(dim=(1, 2))
    return -(target * log_mix).sum(dim=(1, 2)) - entropy


def trajectory_l1(pred: Tensor, label: Tensor) -> Tensor:
    """(B,) mean absolute error of waypoints, pred and label (B, W, 2)."""
    assert pred.shape == label.shape, (pred.shape, label.shape)
    return (pred - label).abs().mean(dim=(1, 2))


def losses(enc: Encoded, trajectory: Tensor, batch: dict[str, Tensor], config: AffordanceTrainConfig) -> dict[str, Tensor]:
    """Named loss terms (scalars) and their scaled sum under ``"total"``.

    ``batch``: ``contacts`` (B, P, 2), ``contact_mask`` (B, P), ``trajectory`` (B, W, 2).
    """
    terms = {
        "keypoint": chamfer(enc.keypoints, batch["contacts"], batch["contact_mask"]).mean(),
        "heatmap": heatmap_kl(enc, batch["contacts"], batch["contact_mask"], config.heatmap_sigma).mean(),
        "trajectory": trajectory_l1(trajectory, batch["trajectory"]).mean(),
    }
    scales = {"keypoint": config.scale_keypoint, "heatmap": config.scale_heatmap, "trajectory": config.scale_trajectory}
    terms["total"] = sum(scales[k] * v for k, v in terms.items())
    return terms
