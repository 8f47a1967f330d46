"""The learned detector's network: encoder to stride 16, one upsampling path to stride 4, CenterNet heads.

Outputs on the (S, S) stride-4 grid, S = input_size / 4: ``heatmap`` (B, C, S, S) logits of an object of class c
centred in the cell, ``size`` (B, 2, S, S) the box's log width and height (fractions of the image), ``offset``
(B, 2, S, S) the centre's position inside the cell (0..1). :func:`decode` turns them into one box per class.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from swim.detection.config import DetectorModelConfig


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class BoxNet(nn.Module):
    """(B, 3, H, W) float images in 0..1 -> heatmap logits (B, C, H/4, W/4), size (B, 2, ...), offset (B, 2, ...);
    class c is the object ``names[c]``."""

    def __init__(self, config: DetectorModelConfig, names: list[str] | tuple[str, ...]) -> None:
        super().__init__()
        self.config, self.names = config, tuple(names)
        classes = len(self.names)
        w = config.widths
        self.stages = nn.ModuleList([_block(3, w[0], 2), _block(w[0], w[1], 2), _block(w[1], w[2], 2), _block(w[2], w[3], 2)])
        h = config.head_width
        self.lateral = nn.ModuleList([nn.Conv2d(c, h, 1) for c in (w[1], w[2], w[3])])
        self.smooth = nn.Sequential(nn.Conv2d(h, h, 3, 1, 1), nn.ReLU(inplace=True))
        self.heatmap = nn.Conv2d(h, classes, 1)
        self.size = nn.Conv2d(h, 2, 1)
        self.offset = nn.Conv2d(h, 2, 1)
        nn.init.constant_(self.heatmap.bias, -math.log(99.0))  # a prior of 1% objects per cell: stable focal loss

    def forward(self, x: Tensor) -> dict[str, Tensor]:
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        y = self.lateral[2](feats[3])
        for lat, f in ((self.lateral[1], feats[2]), (self.lateral[0], feats[1])):
            y = F.interpolate(y, size=f.shape[-2:], mode="nearest") + lat(f)
        y = self.smooth(y)
        return {"heatmap": self.heatmap(y), "size": self.size(y), "offset": torch.sigmoid(self.offset(y))}


def decode(out: dict[str, Tensor], classes: Tensor) -> tuple[Tensor, Tensor]:
    """One box per image and asked class: the peak of its heatmap. ``classes`` (K,) long -> boxes (B, K, 4)
    normalised (u0, v0, u1, v1), scores (B, K) in 0..1."""
    heat = torch.sigmoid(out["heatmap"][:, classes])  # (B, K, S, S)
    B, K, S, _ = heat.shape
    score, idx = heat.flatten(2).max(-1)  # (B, K)
    row, col = idx // S, idx % S
    gather = lambda t: t.flatten(2).gather(2, idx[:, None, :].expand(B, 2, K))  # noqa: E731 (B, 2, K)
    off, size = gather(out["offset"]), gather(out["size"]).exp()
    cu, cv = (col + off[:, 0]) / S, (row + off[:, 1]) / S
    boxes = torch.stack([cu - size[:, 0] / 2, cv - size[:, 1] / 2, cu + size[:, 0] / 2, cv + size[:, 1] / 2], -1)
    return boxes.clamp(0.0, 1.0), score
