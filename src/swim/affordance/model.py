"""The affordance model G (paper, "Affordance Model"; VRB-like): image -> grasp keypoints + post-grasp hand trajectory.

* Encoder: our ResNet18 (:mod:`swim.nn.resnet`), random init or torchvision-layout weights from a local file.
* Decoder: U-Net upsampling blocks with skips from the encoder stages down to stride 2, ending in K heatmaps.
* Spatial softmax over each heatmap -> K keypoints (u, v) in 0..1 (expected cell centre); mixture weights
  over the K keypoints from the pooled feature, so "the best keypoint" and VRB-style sampling are defined.
* Trajectory head: a transformer encoder (self-attention; 6 layers, 8 heads in the paper preset) over
  [grasp token, pooled token, stride-32 spatial tokens, W waypoint queries]; each query gives the offset of one
  waypoint from the grasp point, so the trajectory is conditioned on where the hand grasps.

Images enter as float (B, 3, H, W) in 0..1 at ``config.image_size`` (ImageNet normalisation is inside).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from swim.affordance.config import AffordanceModelConfig
from swim.nn.resnet import ResNet, load_torchvision_weights

_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class Encoded(NamedTuple):
    """G's image-only outputs. K keypoints, heatmaps of h x w = image_size/2, T memory tokens."""

    log_heatmaps: Tensor  # (B, K, h, w) float32, log-probabilities over cells (spatial softmax)
    keypoints: Tensor  # (B, K, 2) float32 (u, v) in 0..1
    log_weights: Tensor  # (B, K) float32 log mixture weights over the keypoints
    memory: Tensor  # (B, T, d_model) image tokens for the trajectory head


class _UpBlock(nn.Module):
    """Upsample x2, concatenate the skip, two 3x3 conv-BN-ReLU."""

    def __init__(self, in_ch: int, skip_ch: int, out_ch: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_ch + skip_ch, out_ch, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
        )

    def forward(self, x: Tensor, skip: Tensor) -> Tensor:
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.body(torch.cat([x, skip], dim=1))


def spatial_softmax(logits: Tensor, temperature: float = 1.0) -> tuple[Tensor, Tensor]:
    """(B, K, h, w) logits -> (log-probabilities (B, K, h, w), expected cell centres (B, K, 2) as (u, v) in 0..1)."""
    B, K, h, w = logits.shape
    logp = F.log_softmax(logits.float().reshape(B, K, h * w) / temperature, dim=-1)
    p = logp.exp().reshape(B, K, h, w)
    us = (torch.arange(w, device=logits.device, dtype=torch.float32) + 0.5) / w
    vs = (torch.arange(h, device=logits.device, dtype=torch.float32) + 0.5) / h
    u = (p.sum(dim=2) * us).sum(dim=-1)
    v = (p.sum(dim=3) * vs).sum(dim=-1)
    return logp.reshape(B, K, h, w), torch.stack([u, v], dim=-1)


class AffordanceModel(nn.Module):
    """G. ``encode(images)`` once per image; ``trajectory(memory, grasp)`` for any number of grasps per image."""

    def __init__(self, config: AffordanceModelConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.encoder = ResNet(widths=c.widths, num_classes=None)
        w0, w1, w2, w3 = c.widths
        d = c.decoder_width
        self.up3 = _UpBlock(w3, w2, 8 * d)
        self.up2 = _UpBlock(8 * d, w1, 4 * d)
        self.up1 = _UpBlock(4 * d, w0, 2 * d)
        self.up0 = _UpBlock(2 * d, w0, d)
        self.heatmap = nn.Conv2d(d, c.num_keypoints, 1)
        self.weight_head = nn.Linear(w3, c.num_keypoints)
        # trajectory head
        side = c.image_size // 32
        self.spatial_proj = nn.Linear(w3, c.d_model)
        self.pooled_proj = nn.Linear(w3, c.d_model)
        self.spatial_pos = nn.Parameter(torch.zeros(1, side * side, c.d_model))
        self.grasp_embed = nn.Sequential(nn.Linear(2, c.d_model), nn.GELU(), nn.Linear(c.d_model, c.d_model))
        self.queries = nn.Parameter(torch.zeros(1, c.num_waypoints, c.d_model))
        layer = nn.TransformerEncoderLayer(
            c.d_model, c.heads, dim_feedforward=c.ff_mult * c.d_model, dropout=c.dropout, activation="gelu",
            batch_first=True, norm_first=True,
        )
        self.transformer = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.out_norm = nn.LayerNorm(c.d_model)
        self.waypoint_head = nn.Linear(c.d_model, 2)
        nn.init.normal_(self.spatial_pos, std=0.02)
        nn.init.normal_(self.queries, std=0.02)
        nn.init.zeros_(self.waypoint_head.weight)
        nn.init.zeros_(self.waypoint_head.bias)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)
        if c.pretrained:
            load_torchvision_weights(self.encoder, c.pretrained)

    def encode(self, images: Tensor) -> Encoded:
        """(B, 3, S, S) float 0..1 -> :class:`Encoded` (heatmaps at S/2)."""
        S = self.config.image_size
        if images.ndim != 4 or images.shape[1:] != (3, S, S):
            raise ValueError(f"AffordanceModel.encode: images of shape {tuple(images.shape)}, expected (B, 3, {S}, {S}); "
                             "resize with swim.affordance.data.prepare_image")
        x = (images - self.mean) / self.std
        f0, f1, f2, f3, f4 = self.encoder.stages(x)
        h = self.up3(f4, f3)
        h = self.up2(h, f2)
        h = self.up1(h, f1)
        h = self.up0(h, f0)
        log_heatmaps, keypoints = spatial_softmax(self.heatmap(h), self.config.softmax_temperature)
        pooled = f4.mean(dim=(2, 3))
        log_weights = F.log_softmax(self.weight_head(pooled).float(), dim=-1)
        spatial = self.spatial_proj(f4.flatten(2).transpose(1, 2)) + self.spatial_pos
        memory = torch.cat([self.pooled_proj(pooled)[:, None], spatial], dim=1)
        return Encoded(log_heatmaps, keypoints, log_weights, memory)

    def trajectory(self, memory: Tensor, grasp: Tensor, image_index: Tensor | None = None) -> Tensor:
        """Waypoints (M, W, 2) in 0..1-ish coordinates for grasps (M, 2) on images ``memory[image_index]``.

        ``image_index`` (M,) long picks each grasp's image (default: grasp i on image i), so N proposals
        on one image share one encoder pass.
        """
        if image_index is not None:
            memory = memory[image_index]
        if grasp.shape != (memory.shape[0], 2):
            raise ValueError(f"AffordanceModel.trajectory: grasp {tuple(grasp.shape)}, expected ({memory.shape[0]}, 2)")
        g = self.grasp_embed(grasp.to(memory.dtype))
        M, W = memory.shape[0], self.config.num_waypoints
        queries = self.queries.expand(M, W, -1) + g[:, None]
        tokens = torch.cat([g[:, None], memory, queries], dim=1)
        out = self.transformer(tokens)[:, -W:]
        offsets = self.waypoint_head(self.out_norm(out)).float()
        return grasp.float()[:, None] + offsets

    def best_keypoint(self, enc: Encoded) -> Tensor:
        """(B, 2): the keypoint with the largest mixture weight."""
        idx = enc.log_weights.argmax(dim=-1)
        return enc.keypoints[torch.arange(idx.shape[0], device=idx.device), idx]

    def forward(self, images: Tensor, grasp: Tensor | None = None) -> tuple[Encoded, Tensor]:
        """Encode and predict the trajectory from ``grasp`` (B, 2), default the best keypoint (detached)."""
        enc = self.encode(images)
        if grasp is None:
            grasp = self.best_keypoint(enc).detach()
        return enc, self.trajectory(enc.memory, grasp)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
