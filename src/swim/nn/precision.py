"""Numeric precision for inference and training: float32, or bfloat16 autocast (AMX on CPUs, tensor cores on GPUs)."""

from __future__ import annotations

import contextlib

import torch

#: accepted names; bf16 aliases give the same autocast
PRECISIONS = {"float32": None, "fp32": None, "bfloat16": torch.bfloat16, "bf16": torch.bfloat16}


def check_precision(precision: str, what: str = "precision") -> None:
    """Raise ValueError unless ``precision`` names a known precision."""
    if precision not in PRECISIONS:
        raise ValueError(f"{what} = {precision!r}: choose one of {', '.join(PRECISIONS)}")


def is_reduced(precision: str) -> bool:
    check_precision(precision)
    return PRECISIONS[precision] is not None


def autocast(precision: str, device: torch.device | str = "cpu") -> contextlib.AbstractContextManager:
    """bf16 autocast on ``device``'s type for a reduced precision, a no-op for float32."""
    check_precision(precision)
    dtype = PRECISIONS[precision]
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=torch.device(device).type, dtype=dtype)
