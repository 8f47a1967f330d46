"""The learned detector's labelled renders on disk and their batches.

A renders folder holds one ``<split>-<task>.npz`` per task and split (``train``, ``heldout``): ``images`` (N, S, S, 3)
uint8, ``boxes`` (N, K, 4) normalised whole-object boxes, ``visible`` (N, K) bool, ``names`` (K,) the object names
(the same K names in every file). Any labelled images in this layout train the detector: renders of another
simulator, or photos labelled by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from swim.detection.base import DetectionError
from swim.detection.config import DetectorTrainConfig

FIELDS = ("images", "boxes", "visible", "names")


def read_split(folder: str | Path, split: str, task: str = "*") -> dict[str, np.ndarray]:
    """Every ``<split>-<task>.npz`` of ``folder`` (``task`` "*": all) concatenated, sorted by name; raises naming the
    file and field."""
    files = sorted(Path(folder).glob(f"{split}-{task}.npz"))
    if not files:
        raise DetectionError(f"{folder}: no {split}-{'<task>' if task == '*' else task}.npz renders; make them with `swim detector train` (or "
                             "swim run), or write labelled images in that layout (swim.detection.data)")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in FIELDS}
    for f in files:
        try:
            with np.load(f, allow_pickle=False) as z:
                for k in FIELDS:
                    if k not in z:
                        raise DetectionError(f"{f}: no field {k!r}; a renders file holds {', '.join(FIELDS)}")
                    parts[k].append(z[k])
        except DetectionError:
            raise
        except Exception as exc:  # numpy raises ValueError, OSError, zipfile.BadZipFile for damaged files
            raise DetectionError(f"{f}: not a readable renders file ({exc}); delete it and make the renders again") from exc
        n = len(parts["images"][-1])
        if parts["images"][-1].dtype != np.uint8 or parts["images"][-1].ndim != 4 or n == 0:
            raise DetectionError(f"{f}: field 'images' has shape {parts['images'][-1].shape} dtype "
                                 f"{parts['images'][-1].dtype}; expected (N >= 1, S, S, 3) uint8")
        if parts["boxes"][-1].shape[:1] != (n,) or parts["visible"][-1].shape[:1] != (n,):
            raise DetectionError(f"{f}: fields 'boxes' and 'visible' must have one row per image ({n})")
        if not np.isfinite(parts["boxes"][-1]).all():
            raise DetectionError(f"{f}: field 'boxes' holds NaN or infinite values")
        if list(parts["names"][-1]) != list(parts["names"][0]):
            raise DetectionError(f"{f}: names {list(parts['names'][-1])} differ from {files[0].name}'s "
                                 f"{list(parts['names'][0])}; every renders file labels the same objects")
    return {"images": np.concatenate(parts["images"]), "boxes": np.concatenate(parts["boxes"]).astype(np.float64),
            "visible": np.concatenate(parts["visible"]).astype(bool), "names": np.asarray(parts["names"][0])}


def to_input(images: np.ndarray | Tensor, size: int) -> Tensor:
    """uint8 (B, H, W, 3) -> float (B, 3, size, size) in 0..1 (antialiased bilinear resize)."""
    arr = np.ascontiguousarray(images)
    if not arr.flags.writeable:  # PIL's read-only pixels: torch warns on stderr for those
        arr = arr.copy()
    x = torch.as_tensor(arr).permute(0, 3, 1, 2).float() / 255.0
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return x


def augment(x: Tensor, boxes: Tensor, visible: Tensor, t: DetectorTrainConfig, gen: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """A random crop (resized back), flip and brightness/contrast jitter per image; the boxes (B, K, 4) follow.
    An object left with less than a quarter of its box's width or height in the crop counts as not visible."""
    B, _, S, _ = x.shape
    out, nb = torch.empty_like(x), boxes.clone()
    for i in range(B):
        s = float(t.crop_scale + (1 - t.crop_scale) * torch.rand((), generator=gen))
        u0, v0 = (float(r) * (1 - s) for r in torch.rand(2, generator=gen))
        px, py, side = int(round(u0 * S)), int(round(v0 * S)), max(8, int(round(s * S)))
        out[i] = F.interpolate(x[i:i + 1, :, py:py + side, px:px + side], size=(S, S), mode="bilinear", align_corners=False)[0]
        scale = side / S
        nb[i] = (boxes[i] - torch.tensor([px, py, px, py]) / S) / scale
    kept = nb.clamp(0, 1)
    area_ok = ((kept[..., 2] - kept[..., 0]) >= 0.25 * (nb[..., 2] - nb[..., 0])) & \
              ((kept[..., 3] - kept[..., 1]) >= 0.25 * (nb[..., 3] - nb[..., 1]))
    vis = visible & area_ok & (kept[..., 2] > kept[..., 0]) & (kept[..., 3] > kept[..., 1])
    if t.flip:
        flip = torch.rand(B, generator=gen) < 0.5
        out[flip] = out[flip].flip(-1)
        fl = kept[flip].clone()
        kept[flip] = torch.stack([1 - fl[..., 2], fl[..., 1], 1 - fl[..., 0], fl[..., 3]], -1)
    if t.jitter > 0:
        bright = 1 + t.jitter * (2 * torch.rand(B, 1, 1, 1, generator=gen) - 1)
        contrast = 1 + t.jitter * (2 * torch.rand(B, 1, 1, 1, generator=gen) - 1)
        mean = out.mean((1, 2, 3), keepdim=True)
        out = ((out - mean) * contrast + mean) * bright
    return out.clamp(0, 1), kept, vis


def targets(boxes: Tensor, visible: Tensor, S: int, sigma: float) -> dict[str, Tensor]:
    """CenterNet targets on an (S, S) grid for boxes (B, K, 4) and visible (B, K): ``heatmap`` (B, K, S, S) Gaussians
    at the centres (radius ``sigma`` x the box's size, at least half a cell), ``cell`` (B, K) the centre's flat
    cell index, ``size`` (B, K, 2) log width and height, ``offset`` (B, K, 2) the centre inside its cell."""
    cu, cv = (boxes[..., 0] + boxes[..., 2]) / 2 * S, (boxes[..., 1] + boxes[..., 3]) / 2 * S
    w, h = (boxes[..., 2] - boxes[..., 0]).clamp_min(1e-3), (boxes[..., 3] - boxes[..., 1]).clamp_min(1e-3)
    col, row = cu.floor().clamp(0, S - 1), cv.floor().clamp(0, S - 1)
    grid = torch.arange(S, dtype=torch.float32) + 0.5
    su, sv = (sigma * w * S).clamp_min(0.5), (sigma * h * S).clamp_min(0.5)
    gu = torch.exp(-((grid - (col + 0.5)[..., None]) ** 2) / (2 * su[..., None] ** 2))  # (B, K, S)
    gv = torch.exp(-((grid - (row + 0.5)[..., None]) ** 2) / (2 * sv[..., None] ** 2))
    heat = gv[..., :, None] * gu[..., None, :] * visible[..., None, None]
    return {"heatmap": heat, "cell": (row * S + col).long(), "size": torch.stack([w.log(), h.log()], -1),
            "offset": torch.stack([cu - col, cv - row], -1)}
