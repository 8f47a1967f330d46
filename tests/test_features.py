"""Goal-distance feature backends: bundled EfficientNet-Lite0, R3M from a local file, callables."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image
from sklearn.datasets import load_sample_image

from swim.features import CallableFeatures, FeatureError, cosine_distance, make_backend
from swim.features.efficientnet import EfficientNetLite0Features, SameConv2d, load_efficientnet_lite0
from swim.nn.resnet import resnet18


@pytest.fixture(scope="module")
def lite0() -> EfficientNetLite0Features:
    return make_backend("efficientnet_lite0", input_size=128)


@pytest.fixture(scope="module")
def photos() -> tuple[np.ndarray, np.ndarray]:
    flower = np.ascontiguousarray(load_sample_image("flower.jpg")[:, 100:527])  # a daisy, 427 x 427
    china = np.ascontiguousarray(load_sample_image("china.jpg")[:, 100:527])  # a temple
    return flower, china


def test_bundled_weights_classify_a_daisy(photos):
    """The real check that weights, SAME padding and the TF-Lite normalisation are right: ImageNet class 985."""
    backend = EfficientNetLite0Features()
    x = backend.preprocess(torch.from_numpy(photos[0])[None])
    with torch.inference_mode():
        probs = backend.net.logits(x).softmax(-1)[0]
    assert probs.argmax().item() == 985  # 'daisy'


def test_features_are_deterministic_finite_and_rank_a_perturbed_image_closer(lite0, photos):
    flower, china = (np.asarray(Image.fromarray(p).resize((128, 128), Image.BILINEAR)) for p in photos)
    rng = np.random.default_rng(0)
    noisy = np.clip(flower.astype(np.int16) + rng.integers(-12, 13, flower.shape), 0, 255).astype(np.uint8)
    feats = lite0.encode(np.stack([flower, noisy, china]))
    assert feats.shape == (3, 1280) and feats.dtype == torch.float32 and torch.isfinite(feats).all()
    again = lite0.encode(np.stack([flower, noisy, china]))
    torch.testing.assert_close(again, feats, rtol=0, atol=0)  # same input, same batch: bitwise
    alone = lite0.encode(flower)  # another batch size changes only the summation order
    torch.testing.assert_close(alone[0], feats[0], rtol=1e-3, atol=1e-4)
    d_noisy, d_other = lite0.distance(feats[1], feats[0]), lite0.distance(feats[2], feats[0])
    assert d_noisy < 0.5 * d_other, (d_noisy, d_other)
    dist = lite0.goal_distance(flower, np.stack([china, noisy]))
    assert dist[1] < dist[0]


def test_same_padding_matches_tensorflow_output_sizes():
    conv = SameConv2d(3, 4, 3, stride=2)
    for size in (64, 65, 224):
        assert conv(torch.zeros(1, 3, size, size)).shape[-1] == -(-size // 2)


def test_bad_images_are_a_clear_error(lite0):
    with pytest.raises(FeatureError, match="expected uint8 RGB images"):
        lite0.encode(np.zeros((2, 64, 64, 3), dtype=np.float32))
    with pytest.raises(FeatureError, match="expected uint8 RGB images"):
        lite0.encode(np.zeros((2, 64, 64), dtype=np.uint8))


def write_fake_r3m(path, seed: int = 0) -> torch.nn.Module:
    """A file in R3M's release format: {'r3m': {'module.convnet.<resnet18 names>': ..., 'module.lang_enc...': ...}}."""
    torch.manual_seed(seed)
    net = resnet18(num_classes=None)
    for m in net.modules():  # non-trivial batch-norm statistics, so a wrong load shows
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    state = {f"module.convnet.{k}": v for k, v in net.state_dict().items()}
    state["module.lang_enc.weight"] = torch.zeros(3, 3)
    torch.save({"r3m": state}, path)
    return net.eval()


def test_r3m_loads_the_release_format_and_normalises_inputs_itself(tmp_path):
    path = tmp_path / "model.pt"
    net = write_fake_r3m(path)
    backend = make_backend("r3m", weights=path, input_size=64)
    assert backend.dim == 512 and backend.report.prefix == "module.convnet."
    images = np.random.default_rng(1).integers(0, 256, (3, 48, 48, 3), dtype=np.uint8)
    feats = backend.encode(images)
    # reference: resize to 64, pixels to 0..1, ImageNet mean/std, through the same weights
    x = torch.nn.functional.interpolate(torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255, size=(64, 64),
                                        mode="bilinear", align_corners=False, antialias=True)
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    with torch.inference_mode():
        expected = net((x - mean) / std)
    torch.testing.assert_close(feats, expected, rtol=1e-4, atol=1e-4)


def test_r3m_missing_file_says_where_to_get_it(tmp_path):
    with pytest.raises(FeatureError, match="github.com/facebookresearch/r3m.*--r3m-weights"):
        make_backend("r3m", weights=tmp_path / "absent.pt")
    with pytest.raises(FeatureError, match="no R3M weights file given"):
        make_backend("r3m")


def test_r3m_wrong_file_is_a_clear_error(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"r3m": {"module.convnet.conv1.weight": torch.zeros(64, 3, 7, 7)}}, path)
    with pytest.raises(FeatureError, match="not an R3M ResNet18 checkpoint"):
        make_backend("r3m", weights=path)


def test_callable_backend_and_unknown_names():
    backend = CallableFeatures(lambda imgs: imgs.float().mean(dim=(1, 2)), name="mean-colour")
    f = backend.encode(np.full((4, 8, 8, 3), 7, dtype=np.uint8))
    assert f.shape == (4, 3) and backend.dim == 3
    assert torch.allclose(cosine_distance(f[0], f[1]), torch.tensor(0.0), atol=1e-6)
    bad = CallableFeatures(lambda imgs: imgs.float().mean(), name="scalar")
    with pytest.raises(FeatureError, match="expected \\(N, F\\)"):
        bad.encode(np.zeros((2, 8, 8, 3), dtype=np.uint8))
    with pytest.raises(FeatureError, match="unknown feature backend"):
        make_backend("clip")
    with pytest.raises(FeatureError, match="not found"):
        load_efficientnet_lite0("/nonexistent/weights.pth")


def test_cli_feature_options_reach_the_backend(tmp_path):
    import argparse

    from swim.features import add_feature_args, backend_from_args

    parser = argparse.ArgumentParser()
    add_feature_args(parser)
    path = tmp_path / "model.pt"
    write_fake_r3m(path)
    backend = backend_from_args(parser.parse_args(["--features", "r3m", "--r3m-weights", str(path)]), input_size=32)
    assert backend.name == "r3m"
    with pytest.raises(FeatureError, match="--r3m-weights"):
        backend_from_args(parser.parse_args(["--features", "r3m"]))
