"""PNG grids: reconstructions and open-loop imagination rollouts (predicted vs real frames)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from swim.atomic import atomic_write_bytes
from swim.worldmodel.model import WorldModel


def grid(rows: list[np.ndarray], pad: int = 2) -> np.ndarray:
    """Rows of frames, each (N, H, W, 3) uint8 (N may differ; short rows are left blank) -> one image."""
    H, W = rows[0].shape[1:3]
    cols = max(r.shape[0] for r in rows)
    out = np.full((len(rows) * (H + pad) + pad, cols * (W + pad) + pad, 3), 255, np.uint8)
    for i, row in enumerate(rows):
        for j, frame in enumerate(row):
            y, x = pad + i * (H + pad), pad + j * (W + pad)
            out[y : y + H, x : x + W] = frame
    return out


def save_png(path: str | Path, image: np.ndarray) -> None:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    atomic_write_bytes(path, buf.getvalue())


def _hwc(images: torch.Tensor) -> np.ndarray:
    """(..., 3, H, W) float 0..1 or uint8 -> (..., H, W, 3) uint8."""
    if images.dtype != torch.uint8:
        images = (images.float().clamp(0, 1) * 255).round().to(torch.uint8)
    return images.movedim(-3, -1).cpu().numpy()


def reconstructions_and_rollouts(model: WorldModel, batch: dict[str, torch.Tensor], context: int = 1, max_seqs: int = 4) -> np.ndarray:
    """For up to ``max_seqs`` sequences, three rows each: real frames, posterior reconstructions, and an
    open-loop rollout (frames ``context..`` imagined from the state after frame ``context-1`` under the
    real actions). Padded frames are left blank."""
    images, acts, mask = batch["images"][:max_seqs], batch["actions"][:max_seqs], batch["mask"][:max_seqs]
    states = model.observe(images, acts, mask)
    recon = model.decode(states.feature)
    rows: list[np.ndarray] = []
    for b in range(images.shape[0]):
        n = int(mask[b].sum())
        real = _hwc(images[b, :n])
        rows.append(real)
        rows.append(_hwc(recon[b, :n]))
        c = min(context, n)
        start = states[b, c - 1]
        if n > c:
            feats = model.imagine(start, acts[b : b + 1, c - 1 : n - 1], precision="float32")[0]
            imagined = _hwc(model.decode(feats))
            rows.append(np.concatenate([_hwc(recon[b, :c]), imagined]))
        else:
            rows.append(_hwc(recon[b, :n]))
    return grid(rows)
