"""Linear layers whose float32 CPU products run on the kernel :func:`swim.nn.precision.float32_gemm` chose.

torch's float32 ``F.linear`` on x86 calls MKL's SGEMM, which runs its AVX2 code on AMD CPUs, those with
AVX-512 too; oneDNN's GEMM runs AVX-512 there and measured 2.2x faster on every GEMM shape of W, forward and
backward (a Zen 5, one thread: docs/precision.md). :class:`Linear` is ``nn.Linear`` (the same parameters and
state dict) whose forward and backward call oneDNN where that kernel was chosen, for float32 CPU tensors outside
autocast and torch.compile, whose product has at least :data:`MIN_MACS` multiply-adds; everything else (bf16,
autocast, CUDA, compiled code, small products) is ``F.linear``. The two kernels agree to float rounding, not bit
for bit.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from swim.nn.precision import gemm_kernel

#: oneDNN's call costs ~10 us more than aten's (one thread, Zen 5): 12 x 200 -> 200 (480k multiply-adds) took
#: 18 us against 13, 12 x 400 -> 600 (2.9M) 52 against 68; smaller products stay on aten
MIN_MACS = 1 << 20


class Linear(nn.Linear):
    """``nn.Linear`` on the chosen float32 kernel: (..., in_features) -> (..., out_features)."""

    def forward(self, x: Tensor) -> Tensor:
        return linear(x, self.weight, self.bias)


def linear(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """``F.linear``: x (..., in), weight (out, in) (any strides), bias (out,) -> (..., out)."""
    if _onednn(x, weight, bias):
        # the Function sees 2-D rows, so that its output is no view (in-place ops on it, as an inplace activation
        # does, are then allowed); the reshapes are autograd's
        return _OneDNNLinear.apply(x.reshape(-1, x.shape[-1]), weight, bias).reshape(*x.shape[:-1], weight.shape[0])
    return F.linear(x, weight, bias)


def _onednn(x: Tensor, weight: Tensor, bias: Tensor | None) -> bool:
    return (x.device.type == "cpu" and x.dtype == weight.dtype == torch.float32
            and x.numel() // max(x.shape[-1], 1) * weight.numel() >= MIN_MACS
            and (bias is None or bias.dtype == torch.float32) and not torch.is_autocast_enabled("cpu")
            and not torch.compiler.is_compiling() and gemm_kernel() == "onednn")


def _plain(t: Tensor) -> Tensor:
    """``t`` (R, C) if it is row- or column-major and dense, else a contiguous copy: oneDNN reads those two layouts
    in place but falls back to a reference kernel on others (a column slice of a weight: ~0.1 GFLOP/s, measured)."""
    return t if t.is_contiguous() or t.t().is_contiguous() else t.contiguous()


def _product(a: Tensor, b_t: Tensor, bias: Tensor | None = None) -> Tensor:
    """a (M, K) @ b_t.T (+ bias), b_t (N, K) -> (M, N) on oneDNN."""
    return torch.ops.mkldnn._linear_pointwise(_plain(a), _plain(b_t), bias, "none", [], "")


class _OneDNNLinear(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:  # type: ignore[override]
        """x (M, in), weight (out, in), bias (out,) -> (M, out)."""
        ctx.save_for_backward(x, weight)
        ctx.has_bias = bias is not None
        return _product(x, weight, bias)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, Tensor | None, Tensor | None]:  # type: ignore[override]
        x, weight = ctx.saved_tensors
        gx = gw = gb = None
        if ctx.needs_input_grad[0]:
            gx = _product(grad, weight.t())  # g @ W
        if ctx.needs_input_grad[1]:
            gw = _product(grad.t(), x.t())  # g^T @ x
        if ctx.has_bias and ctx.needs_input_grad[2]:
            gb = grad.sum(0)
        return gx, gw, gb
