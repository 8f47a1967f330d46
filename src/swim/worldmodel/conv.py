"""The Dreamer-style convolutional encoder/decoder pair (the CPU default, 64x64).

Encoder: stride-2 4x4 convolutions, channels depth * (1, 2, 4, 8, ...), ELU, down to a 4x4 map,
flattened. Decoder: a linear layer to the 4x4 map, then the mirror image with transposed convolutions.
Images enter as float (N, 3, H, W) in [-0.5, 0.5]; the decoder returns the mean image in that range.
Activations run channels-last (NHWC): oneDNN's convolutions, bf16 above all, are much faster in that
layout (the conv pair's forward + backward at 160 x 64x64 under bf16 autocast: ~2x, measured); the
values are those of the NCHW computation up to float rounding.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from swim.nn.linear import Linear
from swim.worldmodel.config import WorldModelConfig


class ConvEncoder(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels = 3
        for i in range(cfg.conv_layers):
            out = cfg.conv_depth * 2**i
            layers += [nn.Conv2d(channels, out, 4, 2, 1), nn.ELU()]
            channels = out
        self.net = nn.Sequential(*layers, nn.Flatten())
        side = cfg.image_size // 2**cfg.conv_layers
        self.out_size = channels * side * side

    def forward(self, images: Tensor) -> Tensor:
        """(N, 3, H, W) -> (N, out_size)."""
        return self.net(images.contiguous(memory_format=torch.channels_last))


class ConvDecoder(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        n = cfg.conv_layers
        self.side = cfg.image_size // 2**n
        self.top = cfg.conv_depth * 2 ** (n - 1)
        self.linear = Linear(cfg.feature_size, self.top * self.side * self.side)
        layers: list[nn.Module] = []
        channels = self.top
        for i in reversed(range(n)):
            out = 3 if i == 0 else cfg.conv_depth * 2 ** (i - 1)
            layers.append(nn.ConvTranspose2d(channels, out, 4, 2, 1))
            if i:
                layers.append(nn.ELU())
            channels = out
        self.net = nn.Sequential(*layers)

    def forward(self, features: Tensor) -> Tensor:
        """(N, feature_size) -> mean image (N, 3, H, W)."""
        x = self.linear(features).unflatten(-1, (self.top, self.side, self.side))
        return self.net(x.contiguous(memory_format=torch.channels_last))
