"""Held-out errors of G on a clip directory, in fractions of the image width.

* keypoint_error: distance from G's best keypoint (largest mixture weight) to the nearest true contact point;
* trajectory_error: mean distance of the W predicted waypoints (from the best keypoint) to the label's;
* trajectory_error_true_grasp: the same with the trajectory head given the labelled contact centroid;
* baselines for scale: the image centre as keypoint; a hand that stays at the true contact (no motion);
* precision: what ``precision`` resolved to on the model's device (float32 or bfloat16).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from swim.affordance.config import AffordanceConfig
from swim.affordance.data import ClipSamples
from swim.affordance.model import AffordanceModel
from swim.nn.precision import autocast, resolve


def _dist(a: torch.Tensor, b: torch.Tensor, aspect: torch.Tensor) -> torch.Tensor:
    """Euclidean distance in image-width units of normalised points (..., 2); aspect = H / W broadcast."""
    d = a - b
    return torch.sqrt(d[..., 0] ** 2 + (d[..., 1] * aspect) ** 2)


@torch.no_grad()
def evaluate(
    model: AffordanceModel, clips: str | Path, config: AffordanceConfig, *, batch_size: int = 64, precision: str = "auto"
) -> dict[str, float | int | str]:
    """Mean (and median keypoint) errors over every clip in ``clips`` (no augmentation)."""
    data = ClipSamples(clips, config)
    device = next(model.parameters()).device
    precision = resolve(precision, device)
    loader = torch.utils.data.DataLoader(data, batch_size=batch_size, sampler=[(i, -1) for i in range(len(data))])
    model.eval()
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("kp", "traj", "traj_true", "kp_centre", "traj_static")}
    for batch in loader:
        batch = {k: v.to(device) for k, v in batch.items()}
        aspect = batch["aspect"]
        with autocast(precision, device):
            enc, traj = model(batch["image"])
            traj_true = model.trajectory(enc.memory, batch["grasp"])
        best = model.best_keypoint(enc)
        contacts, mask = batch["contacts"], batch["contact_mask"]
        inf = torch.tensor(float("inf"), device=device)

        def nearest(point: torch.Tensor) -> torch.Tensor:
            return torch.where(mask, _dist(point[:, None], contacts, aspect[:, None]), inf).amin(dim=1)

        label = batch["trajectory"]
        parts["kp"].append(nearest(best))
        parts["kp_centre"].append(nearest(torch.full_like(best, 0.5)))
        parts["traj"].append(_dist(traj.float(), label, aspect[:, None]).mean(dim=1))
        parts["traj_true"].append(_dist(traj_true.float(), label, aspect[:, None]).mean(dim=1))
        parts["traj_static"].append(_dist(batch["grasp"][:, None], label, aspect[:, None]).mean(dim=1))
    v = {k: torch.cat(p).cpu().numpy() for k, p in parts.items()}
    return {
        "clips": int(len(data)),
        "keypoint_error": float(v["kp"].mean()),
        "keypoint_error_median": float(np.median(v["kp"])),
        "trajectory_error": float(v["traj"].mean()),
        "trajectory_error_true_grasp": float(v["traj_true"].mean()),
        "baseline_keypoint_error_centre": float(v["kp_centre"].mean()),
        "baseline_trajectory_error_static": float(v["traj_static"].mean()),
        "precision": precision,
    }
