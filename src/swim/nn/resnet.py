"""ResNet18 of our own, with torchvision's parameter names and layout, and a loader for local weight files.

Parameter and buffer names equal torchvision's ``resnet18`` (``conv1``, ``bn1``, ``layer1.0.conv1``,
..., ``layer4.1.downsample.0`` ... ``fc``), so an ImageNet or R3M state dict loads unchanged. The network
never downloads anything: :func:`load_torchvision_weights` reads a file the user has (``.pth``/``.pt``
through ``torch.load(weights_only=True)``, or ``.safetensors``), strips a prefix such as R3M's
``module.convnet.`` and reports missing and unexpected keys.

Besides ``forward`` (logits, or pooled features when ``num_classes`` is None), :meth:`ResNet.stages`
returns the feature maps of the stem and the four stages, which a U-Net decoder uses as skips.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor, nn

from swim.nn.weights import WeightFileError, read_state_dict

#: (stage widths, blocks per stage) of ResNet18
_RESNET18_LAYERS = (2, 2, 2, 2)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with batch norm and an identity (or 1x1-projected) shortcut; torchvision's names."""

    expansion = 1

    def __init__(self, in_planes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=1, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_planes != planes:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_planes, planes, 1, stride=stride, bias=False),
                nn.BatchNorm2d(planes),
            )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """ResNet with BasicBlocks. Input (B, 3, H, W) float, ImageNet-normalised; see :func:`resnet18`.

    ``widths`` are the four stage widths (64, 128, 256, 512 for the real ResNet18; narrower ones make
    small CPU models with the same structure, but only the standard widths load published weights).
    """

    def __init__(
        self,
        layers: tuple[int, int, int, int] = _RESNET18_LAYERS,
        widths: tuple[int, int, int, int] = (64, 128, 256, 512),
        num_classes: int | None = 1000,
    ) -> None:
        super().__init__()
        if len(layers) != 4 or len(widths) != 4 or min(layers) < 1 or min(widths) < 1:
            raise ValueError(f"ResNet: layers {layers} and widths {widths} must be 4 positive integers each")
        self.widths = tuple(int(w) for w in widths)
        stem = self.widths[0]
        self.conv1 = nn.Conv2d(3, stem, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(stem)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        in_planes = stem
        for i, (n, width) in enumerate(zip(layers, self.widths)):
            blocks = []
            for j in range(n):
                blocks.append(BasicBlock(in_planes, width, stride=2 if (i > 0 and j == 0) else 1))
                in_planes = width
            setattr(self, f"layer{i + 1}", nn.Sequential(*blocks))
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc: nn.Module = nn.Linear(in_planes, num_classes) if num_classes else nn.Identity()
        self._init_weights()

    def _init_weights(self) -> None:
        # torchvision's init: Kaiming for convs, BN weight 1 / bias 0
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def out_channels(self) -> int:
        return self.widths[-1]

    def stages(self, x: Tensor) -> list[Tensor]:
        """Feature maps [stem (B, w0, H/2, W/2), layer1 (H/4), layer2 (H/8), layer3 (H/16), layer4 (H/32)]."""
        stem = self.relu(self.bn1(self.conv1(x)))
        out = [stem]
        h = self.maxpool(stem)
        for name in ("layer1", "layer2", "layer3", "layer4"):
            h = getattr(self, name)(h)
            out.append(h)
        return out

    def forward(self, x: Tensor) -> Tensor:
        """(B, 3, H, W) -> (B, num_classes) logits, or (B, 512) pooled features without a classifier."""
        h = self.stages(x)[-1]
        return self.fc(torch.flatten(self.avgpool(h), 1))


def resnet18(num_classes: int | None = 1000, widths: tuple[int, int, int, int] = (64, 128, 256, 512)) -> ResNet:
    """A randomly initialised ResNet18 (torchvision's layout). ``num_classes=None`` drops the classifier."""
    return ResNet(_RESNET18_LAYERS, widths, num_classes)


@dataclass
class WeightLoadReport:
    """What :func:`load_torchvision_weights` did: keys loaded, and those it could not match."""

    path: Path
    prefix: str
    loaded: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)  # in the model, not in the file
    unexpected: list[str] = field(default_factory=list)  # in the file, not in the model


def _detect_prefix(keys: list[str], anchor: str = "layer1.0.conv1.weight") -> str:
    """The prefix in front of torchvision names (e.g. R3M's ``module.convnet.``), found from an unambiguous key."""
    hits = sorted((k[: -len(anchor)] for k in keys if k.endswith(anchor)), key=len)
    return hits[0] if hits else ""


def load_torchvision_weights(
    model: nn.Module,
    path: str | Path,
    *,
    prefix: str | None = None,
    strict: bool = True,
    ignore: tuple[str, ...] = ("fc.",),
) -> WeightLoadReport:
    """Copy torchvision-layout ResNet weights from a local file into ``model``.

    ``prefix``: stripped from the file's keys (``None`` finds it from ``conv1.weight``, e.g. R3M's
    ``module.convnet.``). Keys starting with an entry of ``ignore`` (the classifier by default) are
    skipped on both sides. With ``strict`` any missing key, unexpected key or shape mismatch raises
    :class:`WeightFileError` listing them; otherwise the matching keys are loaded and the rest reported.
    """
    path = Path(path)
    raw = read_state_dict(path)
    if prefix is None:
        prefix = _detect_prefix(list(raw))
    state = {k[len(prefix):]: v for k, v in raw.items() if k.startswith(prefix)}
    foreign = sorted(k for k in raw if not k.startswith(prefix))

    def kept(k: str) -> bool:
        return not any(k.startswith(p) for p in ignore) and not k.endswith("num_batches_tracked")

    target = model.state_dict()
    report = WeightLoadReport(path=path, prefix=prefix)
    report.missing = sorted(k for k in target if kept(k) and k not in state)
    report.unexpected = sorted([k for k in state if kept(k) and k not in target] + foreign)
    shape_errors = [
        f"{k}: file {tuple(state[k].shape)} vs model {tuple(target[k].shape)}"
        for k in target
        if kept(k) and k in state and state[k].shape != target[k].shape
    ]
    if shape_errors or (strict and (report.missing or report.unexpected)):
        parts = []
        if shape_errors:
            parts.append(f"shape mismatch ({len(shape_errors)}): {shape_errors[:5]}")
        if report.missing:
            parts.append(f"missing in file ({len(report.missing)}): {report.missing[:8]}")
        if report.unexpected:
            parts.append(f"unexpected in file ({len(report.unexpected)}): {report.unexpected[:8]}")
        raise WeightFileError(
            f"{path}: weights do not fit the model (prefix {prefix!r}): " + "; ".join(parts)
            + ". Pass the right prefix, a ResNet18 file with torchvision names, or strict=False."
        )
    with torch.no_grad():
        for k, v in state.items():
            if kept(k) and k in target:
                target[k].copy_(v.to(target[k].dtype))
                report.loaded.append(k)
    return report
