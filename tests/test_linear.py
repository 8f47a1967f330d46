"""swim.nn.linear: float32 linears on oneDNN agree with F.linear, forward and backward, in every layout W uses;
everything that is not float32 on the CPU outside autocast stays on F.linear; W trains and imagines the same."""

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from swim.nn import precision as P
from swim.nn.linear import Linear, linear

pytestmark = pytest.mark.skipif(not P.onednn_linear()[0], reason=f"oneDNN's linear: {P.onednn_linear()[1]}")


def _kernel(monkeypatch, name: str) -> None:
    monkeypatch.setenv(P.GEMM_ENV, name)
    P.clear_cache()


@pytest.fixture
def onednn(monkeypatch):
    _kernel(monkeypatch, "onednn")
    yield
    P.clear_cache()


def _grads(x, w, b, fn):
    leaves = [t.detach().clone().requires_grad_(t.requires_grad) if t is not None else None for t in (x, w, b)]
    y = fn(*leaves)
    (y * torch.linspace(-1, 1, y.numel()).reshape(y.shape)).sum().backward()
    return y.detach(), [t.grad if t is not None and t.requires_grad else None for t in leaves], y.grad_fn


@pytest.mark.parametrize("case", ["2d", "3d", "no_bias", "weight_column_slice", "strided_input", "frozen_weight"])
def test_onednn_linear_matches_f_linear_forward_and_backward(onednn, case):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 5, 12, generator=g) if case == "3d" else torch.randn(7, 12, generator=g)
    w = torch.randn(9, 12, generator=g)
    b = None if case == "no_bias" else torch.randn(9, generator=g)
    if case == "weight_column_slice":  # the GRU's shared-state path slices its weight's columns
        w = torch.randn(9, 20, generator=g)[:, 3:15]
    if case == "strided_input":
        x = torch.randn(7, 30, generator=g)[:, ::2][:, :12]
    x.requires_grad_(True)
    w.requires_grad_(case != "frozen_weight")
    if b is not None:
        b.requires_grad_(True)
    y, grads, fn = _grads(x, w, b, linear)
    y_ref, grads_ref, _ = _grads(x, w, b, F.linear)
    assert "OneDNN" in type(fn).__name__  # the oneDNN path ran, not a silent F.linear
    torch.testing.assert_close(y, y_ref, rtol=1e-5, atol=1e-5)
    for got, want in zip(grads, grads_ref):
        assert (got is None) == (want is None)
        if got is not None:
            assert got.shape == want.shape
            torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


def test_other_dtypes_autocast_and_the_aten_kernel_stay_on_f_linear(onednn, monkeypatch):
    x, w = torch.randn(3, 4, requires_grad=True), torch.randn(5, 4)
    assert "OneDNN" in type(linear(x, w).grad_fn).__name__
    assert "OneDNN" not in type(linear(x.double(), w.double()).grad_fn).__name__
    with torch.autocast("cpu", torch.bfloat16):
        y = linear(x, w)
    assert y.dtype == torch.bfloat16 and "OneDNN" not in type(y.grad_fn).__name__
    assert linear(torch.zeros(0, 4), w).shape == (0, 5)
    _kernel(monkeypatch, "aten")
    assert "OneDNN" not in type(linear(x, w).grad_fn).__name__


def test_linear_is_an_nn_linear_with_the_same_state_dict():
    layer = Linear(4, 3)
    assert isinstance(layer, nn.Linear) and set(layer.state_dict()) == set(nn.Linear(4, 3).state_dict())
    plain = nn.Linear(4, 3)
    plain.load_state_dict(layer.state_dict())
    x = torch.randn(2, 4)
    torch.testing.assert_close(layer(x), plain(x))


def test_world_model_trains_and_imagines_alike_on_both_kernels(monkeypatch, one_torch_thread):
    from swim.worldmodel.config import TrainConfig, WorldModelConfig
    from swim.worldmodel.model import WorldModel

    cfg, tc = WorldModelConfig.preset("debug"), TrainConfig.preset("debug")
    torch.manual_seed(0)
    init = WorldModel(cfg).state_dict()
    B, T, s = 3, 5, cfg.image_size
    g = torch.Generator().manual_seed(1)
    batch = {"images": torch.randint(0, 256, (B, T, 3, s, s), generator=g, dtype=torch.uint8),
             "actions": torch.rand(B, T - 1, 9, generator=g), "mask": torch.ones(B, T, dtype=torch.bool)}
    acts = torch.rand(64, 6, 9, generator=g)
    out = {}
    for kernel in ("aten", "onednn"):
        _kernel(monkeypatch, kernel)
        model = WorldModel(cfg)
        model.load_state_dict(init)
        loss, _ = model(batch, model.rssm.draw_noise((B, T), torch.Generator().manual_seed(2)), tc)
        loss.backward()
        start = model.observe(batch["images"][:1], batch["actions"][:1])[:, -1]
        feats = model.imagine(start, acts, precision="float32")
        goal = model.features(batch["images"][0, -1:])[0]
        out[kernel] = (loss.detach(), {n: p.grad for n, p in model.named_parameters()}, feats, model.reward(feats, goal))
    P.clear_cache()
    (la, ga, fa, ra), (lo, go, fo, ro) = out["aten"], out["onednn"]
    torch.testing.assert_close(lo, la, rtol=1e-4, atol=1e-4)
    for name in ga:
        torch.testing.assert_close(go[name], ga[name], rtol=1e-3, atol=1e-4, msg=lambda m: f"{name}: {m}")
    torch.testing.assert_close(fo, fa, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(ro, ra, rtol=1e-4, atol=1e-4)
