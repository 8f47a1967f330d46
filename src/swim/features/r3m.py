"""R3M (ResNet18) goal features from a local weights file; the paper's reward space (Nair et al., 2022).

R3M's released checkpoint (``model.pt`` of the ``resnet18`` model, from https://github.com/facebookresearch/r3m)
is a dict whose ``'r3m'`` entry is a state dict with keys ``module.convnet.<torchvision resnet18 names>``
(plus R3M's language heads, ignored here); the classifier is an identity, so features are the 512-d pooled
output. R3M normalises its inputs itself: pixels to 0..1, then ImageNet mean and std, at 224 x 224.
The file is read with ``torch.load(weights_only=True)`` (no code is unpickled) or as ``.safetensors``.
Nothing is downloaded: the user passes the path.
"""

from __future__ import annotations

from pathlib import Path

from swim.features.base import IMAGENET_MEAN, IMAGENET_STD, FeatureError, ModuleBackend

R3M_URL = "https://github.com/facebookresearch/r3m"
FEATURE_DIM = 512


def missing_weights_message(path: str | Path | None) -> str:
    where = f"{path}: no such file. " if path else "no R3M weights file given. "
    return (
        where + "R3M features need R3M's ResNet18 checkpoint on local disk: download the 'resnet18' model "
        f"(model.pt) from {R3M_URL} (README, 'Pretrained models') on a machine with internet access, copy it here, "
        "and pass it with `--r3m-weights PATH` (library: R3MFeatures(path) or make_backend('r3m', weights=PATH)). "
        "Without it, use the default backend 'efficientnet_lite0', which loads offline."
    )


class R3MFeatures(ModuleBackend):
    """R3M ResNet18 features (512-d) from the checkpoint at ``path``."""

    name = "r3m"
    dim = FEATURE_DIM

    def __init__(self, path: str | Path | None, input_size: int = 224, **kw) -> None:
        if path is None or not Path(path).is_file():
            raise FeatureError(missing_weights_message(path))
        from swim.nn.resnet import WeightFileError, load_torchvision_weights, resnet18

        net = resnet18(num_classes=None)
        try:
            # R3M files also hold language-model weights outside 'module.convnet.': not strict about extras
            report = load_torchvision_weights(net, path, strict=False)
        except WeightFileError as exc:
            raise FeatureError(f"{exc}. {path} is not an R3M ResNet18 checkpoint? See {R3M_URL}") from exc
        if report.missing or not report.loaded:
            raise FeatureError(
                f"{path}: not an R3M ResNet18 checkpoint: {len(report.missing)} ResNet18 weights missing "
                f"(e.g. {report.missing[:4]}) under prefix {report.prefix!r}; expected keys like "
                f"'module.convnet.layer1.0.conv1.weight' in the file's 'r3m' entry. See {R3M_URL}"
            )
        self.report = report
        super().__init__(net, IMAGENET_MEAN, IMAGENET_STD, input_size, **kw)
