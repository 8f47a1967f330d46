"""NVAE-style encoder/decoder as in FitVid, one cell per block, no skips between encoder and decoder.

Encoder stage: stride-2 conv, then a residual cell (norm, swish, 3x3 conv, norm, swish, 3x3 conv,
squeeze-excite). Decoder stage: nearest upsampling + 3x3 conv, then a residual cell (norm, 1x1
expand, norm, swish, 5x5 depthwise, norm, swish, 1x1 project, norm, squeeze-excite).

GroupNorm replaces NVAE's BatchNorm: batch statistics would couple the frames of a batch, so padded
frames and the split of a batch across DDP ranks would change the result.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from swim.nn.linear import Linear
from swim.worldmodel.config import WorldModelConfig


def _norm(channels: int) -> nn.GroupNorm:
    groups = next(g for g in (8, 4, 2, 1) if channels % g == 0)
    return nn.GroupNorm(groups, channels)


class SqueezeExcite(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        mid = max(channels // 16, 4)
        self.fc1 = Linear(channels, mid)
        self.fc2 = Linear(mid, channels)

    def forward(self, x: Tensor) -> Tensor:
        gate = self.fc2(F.relu(self.fc1(x.mean((2, 3))))).sigmoid()
        return x * gate[:, :, None, None]


class EncoderCell(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            _norm(channels), nn.SiLU(), nn.Conv2d(channels, channels, 3, padding=1),
            _norm(channels), nn.SiLU(), nn.Conv2d(channels, channels, 3, padding=1),
            SqueezeExcite(channels),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + 0.1 * self.body(x)


class DecoderCell(nn.Module):
    def __init__(self, channels: int, expand: int = 3) -> None:
        super().__init__()
        wide = channels * expand
        self.body = nn.Sequential(
            _norm(channels), nn.Conv2d(channels, wide, 1),
            _norm(wide), nn.SiLU(), nn.Conv2d(wide, wide, 5, padding=2, groups=wide),
            _norm(wide), nn.SiLU(), nn.Conv2d(wide, channels, 1),
            _norm(channels), SqueezeExcite(channels),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + 0.1 * self.body(x)


class NVAEEncoder(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels = 3
        for out in cfg.nvae_channels:
            layers += [nn.Conv2d(channels, out, 3, 2, 1), EncoderCell(out)]
            channels = out
        side = cfg.image_size // 2 ** len(cfg.nvae_channels)
        self.net = nn.Sequential(*layers, nn.SiLU(), nn.Flatten(), Linear(channels * side * side, cfg.embed))
        self.out_size = cfg.embed

    def forward(self, images: Tensor) -> Tensor:
        """(N, 3, H, W) -> (N, embed)."""
        return self.net(images)


class NVAEDecoder(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        chans = list(reversed(cfg.nvae_channels))
        self.side = cfg.image_size // 2 ** len(chans)
        self.top = chans[0]
        self.linear = Linear(cfg.feature_size, self.top * self.side * self.side)
        layers: list[nn.Module] = []
        channels = self.top
        for out in chans[1:] + [chans[-1]]:
            layers += [nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(channels, out, 3, padding=1), DecoderCell(out)]
            channels = out
        self.net = nn.Sequential(*layers, nn.SiLU(), nn.Conv2d(channels, 3, 3, padding=1))

    def forward(self, features: Tensor) -> Tensor:
        """(N, feature_size) -> mean image (N, 3, H, W)."""
        return self.net(self.linear(features).unflatten(-1, (self.top, self.side, self.side)))
