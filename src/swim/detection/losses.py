"""The learned detector's losses: CenterNet's focal loss on the centre heatmaps, L1 on size and offset at the centres."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def focal_loss(logits: Tensor, target: Tensor, alpha: float = 2.0, beta: float = 4.0) -> Tensor:
    """CenterNet's penalty-reduced focal loss of heatmap logits (B, K, S, S) against Gaussian targets, per object."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = (target >= 1.0 - 1e-6).float()
    pos_loss = -(F.logsigmoid(logits) * (1 - p) ** alpha * pos).sum()
    neg_loss = -(F.logsigmoid(-logits) * p ** alpha * (1 - target) ** beta * (1 - pos)).sum()
    return (pos_loss + neg_loss) / pos.sum().clamp_min(1.0)


def losses(out: dict[str, Tensor], tg: dict[str, Tensor], visible: Tensor, scale_size: float) -> dict[str, Tensor]:
    """Named terms and their ``total`` for the network's outputs ``out`` and the targets of :func:`swim.detection.data.targets`."""
    B, K = visible.shape
    heat = focal_loss(out["heatmap"], tg["heatmap"])

    def at_centres(t: Tensor) -> Tensor:  # (B, 2, S, S) -> (B, K, 2)
        return t.flatten(2).gather(2, tg["cell"][:, None, :].expand(B, 2, K)).transpose(1, 2)

    m = visible.float()[..., None]
    n = m.sum().clamp_min(1.0)
    size = (F.l1_loss(at_centres(out["size"]), tg["size"], reduction="none") * m).sum() / n
    offset = (F.l1_loss(at_centres(out["offset"]), tg["offset"], reduction="none") * m).sum() / n
    return {"heatmap": heat, "size": size, "offset": offset, "total": heat + scale_size * (size + offset)}
