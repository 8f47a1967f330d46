"""swim.nn.linear: float32 linears on oneDNN agree with F.linear, forward and backward, in every layout W uses;
everything that is not float32 on the CPU outside autocast stays on F.linear; W trains and imagines the same."""

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from swim.nn import linear as L, precision as P
from swim.nn.linear import MIN_MACS, Linear, linear

pytestmark = pytest.mark.skipif(not P.onednn_linear()[0], reason=f"oneDNN's linear: {P.onednn_linear()[1]}")


def _kernel(monkeypatch, name: str) -> None:
    monkeypatch.setenv(P.GEMM_ENV, name)
    P.clear_cache()


@pytest.fixture
def onednn(monkeypatch):
    _kernel(monkeypatch, "onednn")
    yield
    P.clear_cache()


def _on_onednn(t: torch.Tensor) -> bool:
    """Whether ``t``'s autograd graph holds the oneDNN linear (a node of :class:`_OneDNNLinear`)."""
    todo, seen = [t.grad_fn], set()
    while todo:
        node = todo.pop()
        if node is None or node in seen:
            continue
        seen.add(node)
        if "OneDNN" in type(node).__name__:
            return True
        todo += [n for n, _ in node.next_functions]
    return False


def _grads(x, w, b, fn):
    leaves = [t.detach().clone().requires_grad_(t.requires_grad) if t is not None else None for t in (x, w, b)]
    y = fn(*leaves)
    (y * torch.linspace(-1, 1, y.numel()).reshape(y.shape)).sum().backward()
    return y.detach(), [t.grad if t is not None and t.requires_grad else None for t in leaves], _on_onednn(y)


@pytest.mark.parametrize("case", ["2d", "3d", "3d_transposed", "no_bias", "weight_column_slice", "strided_input",
                                  "frozen_weight", "inplace_after"])
def test_onednn_linear_matches_f_linear_forward_and_backward(onednn, case):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 16, 120, generator=g) if case == "3d" else torch.randn(64, 120, generator=g)
    w = torch.randn(150, 120, generator=g)
    b = None if case == "no_bias" else torch.randn(150, generator=g)
    if case == "weight_column_slice":  # the GRU's shared-state path slices its weight's columns
        w = torch.randn(150, 200, generator=g)[:, 30:150]
    if case == "strided_input":
        x = torch.randn(64, 300, generator=g)[:, ::2][:, :120]
    if case == "3d_transposed":  # imagine() projects its (N, H, 9) actions as (H, N, 9)
        x = torch.randn(16, 4, 120, generator=g).transpose(0, 1)
    assert x.numel() // 120 * w.numel() >= MIN_MACS
    x.requires_grad_(True)
    w.requires_grad_(case != "frozen_weight")
    if b is not None:
        b.requires_grad_(True)
    then = (lambda y: F.elu(y, inplace=True)) if case == "inplace_after" else (lambda y: y)  # an inplace activation
    y, grads, used = _grads(x, w, b, lambda *a: then(linear(*a)))
    y_ref, grads_ref, _ = _grads(x, w, b, lambda *a: then(F.linear(*a)))
    assert used  # the oneDNN path ran, not a silent F.linear
    torch.testing.assert_close(y, y_ref, rtol=1e-4, atol=1e-4)
    for got, want in zip(grads, grads_ref):
        assert (got is None) == (want is None)
        if got is not None:
            assert got.shape == want.shape
            torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)


def test_other_dtypes_autocast_small_products_and_the_aten_kernel_stay_on_f_linear(onednn, monkeypatch):
    x, w = torch.randn(64, 128, requires_grad=True), torch.randn(128, 128)  # 64 x 128 x 128 = MIN_MACS / 1
    assert _on_onednn(linear(x, w))
    assert not _on_onednn(linear(x[:63], w))  # one row fewer: below MIN_MACS
    assert not _on_onednn(linear(x.double(), w.double()))
    with torch.autocast("cpu", torch.bfloat16):
        y = linear(x, w)
    assert y.dtype == torch.bfloat16 and not _on_onednn(y)
    assert linear(torch.zeros(0, 128), w).shape == (0, 128)
    _kernel(monkeypatch, "aten")
    assert not _on_onednn(linear(x, w))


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

    cfg = WorldModelConfig.preset("debug").with_overrides({"deter": 256, "hidden": 256})  # GEMMs above MIN_MACS
    tc = TrainConfig.preset("debug")
    calls = []
    apply = L._OneDNNLinear.apply
    monkeypatch.setattr(L._OneDNNLinear, "apply", lambda *a: calls.append(a[1].shape) or apply(*a))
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
        if kernel == "aten":
            assert not calls
    P.clear_cache()
    assert len(calls) > 10  # the oneDNN run used it, in training and in the rollout
    (la, ga, fa, ra), (lo, go, fo, ro) = out["aten"], out["onednn"]
    torch.testing.assert_close(lo, la, rtol=1e-4, atol=1e-4)
    for name in ga:
        torch.testing.assert_close(go[name], ga[name], rtol=1e-3, atol=1e-4, msg=lambda m: f"{name}: {m}")
    torch.testing.assert_close(fo, fa, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(ro, ra, rtol=1e-4, atol=1e-4)


def test_onednn_linear_repeats_bit_for_bit(onednn):
    g = torch.Generator().manual_seed(3)
    x, w, b = torch.randn(64, 300, generator=g), torch.randn(200, 300, generator=g), torch.randn(200, generator=g)
    runs = [_grads(x.requires_grad_(), w.requires_grad_(), b.requires_grad_(), linear)[:2] for _ in range(2)]
    (y1, g1), (y2, g2) = runs
    assert torch.equal(y1, y2) and all(torch.equal(a, c) for a, c in zip(g1, g2))  # same seed, same result
