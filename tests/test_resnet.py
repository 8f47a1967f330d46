"""ResNet18: torchvision layout, loading weights from local .pth / .safetensors files with prefixes."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import save_file

from swim.nn.resnet import WeightFileError, load_torchvision_weights, resnet18

# a few names and shapes of torchvision's resnet18 state dict (checked against torchvision 0.2x)
TORCHVISION_SHAPES = {
    "conv1.weight": (64, 3, 7, 7),
    "bn1.running_var": (64,),
    "layer1.0.conv1.weight": (64, 64, 3, 3),
    "layer2.0.downsample.0.weight": (128, 64, 1, 1),
    "layer2.0.downsample.1.running_mean": (128,),
    "layer4.1.bn2.weight": (512,),
    "fc.weight": (1000, 512),
}


def test_layout_matches_torchvision() -> None:
    state = resnet18().state_dict()
    for key, shape in TORCHVISION_SHAPES.items():
        assert tuple(state[key].shape) == shape, key
    assert sum(p.numel() for p in resnet18().parameters()) == 11_689_512  # torchvision's resnet18 count
    assert len([k for k in state if not k.endswith("num_batches_tracked")]) == 102


def test_stages_shapes() -> None:
    model = resnet18(num_classes=None).eval()
    feats = model.stages(torch.zeros(2, 3, 64, 64))
    assert [tuple(f.shape) for f in feats] == [(2, 64, 32, 32), (2, 64, 16, 16), (2, 128, 8, 8), (2, 256, 4, 4), (2, 512, 2, 2)]
    assert model(torch.zeros(2, 3, 64, 64)).shape == (2, 512)


def _randomised_source() -> torch.nn.Module:
    torch.manual_seed(3)
    src = resnet18()
    with torch.no_grad():  # non-trivial BN statistics, so a missed buffer changes the output
        for name, buf in src.named_buffers():
            if "running" in name:
                buf.uniform_(0.5, 1.5)
    return src.eval()


@pytest.mark.parametrize("suffix,prefix", [(".pth", ""), (".pth", "module.convnet."), (".safetensors", "encoder.")])
def test_load_from_file_matches_outputs(tmp_path, suffix: str, prefix: str) -> None:
    src = _randomised_source()
    state = {prefix + k: v.clone() for k, v in src.state_dict().items()}
    path = tmp_path / f"weights{suffix}"
    if suffix == ".safetensors":
        save_file(state, str(path))
    else:
        torch.save(state, path)
    torch.manual_seed(99)
    dst = resnet18().eval()
    x = torch.randn(2, 3, 64, 64)
    assert not torch.allclose(src(x), dst(x))
    report = load_torchvision_weights(dst, path, ignore=())
    assert report.prefix == prefix and not report.missing and not report.unexpected
    assert torch.equal(src(x), dst(x))


def test_headless_model_ignores_classifier_and_reports(tmp_path) -> None:
    src = _randomised_source()
    path = tmp_path / "r3m.pt"
    torch.save({"r3m": {"module.convnet." + k: v for k, v in src.state_dict().items()}}, path)  # R3M-like nesting
    dst = resnet18(num_classes=None).eval()
    load_torchvision_weights(dst, path)  # fc.* skipped by default
    x = torch.randn(1, 3, 64, 64)
    src.fc = torch.nn.Identity()
    assert torch.equal(src(x), dst(x))


def test_bad_files_give_clear_errors(tmp_path) -> None:
    with pytest.raises(WeightFileError, match="no such weight file"):
        load_torchvision_weights(resnet18(), tmp_path / "absent.pth")
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(WeightFileError, match="cannot read weights"):
        load_torchvision_weights(resnet18(), junk)
    partial = tmp_path / "partial.safetensors"
    state = resnet18().state_dict()
    save_file({k: v for k, v in state.items() if not k.startswith("layer4")}, str(partial))
    with pytest.raises(WeightFileError, match="missing in file .*layer4"):
        load_torchvision_weights(resnet18(), partial)
    report = load_torchvision_weights(resnet18(), partial, strict=False)
    assert report.missing and all(k.startswith("layer4") for k in report.missing)
    narrow = tmp_path / "narrow.safetensors"
    save_file(resnet18(widths=(16, 32, 64, 128)).state_dict(), str(narrow))
    with pytest.raises(WeightFileError, match="shape mismatch"):
        load_torchvision_weights(resnet18(), narrow)
