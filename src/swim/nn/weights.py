"""Reading weight files safely: a state dict from ``.safetensors`` or ``.pth`` (``weights_only=True``)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from swim.errors import SwimError, reason


class WeightFileError(SwimError, ValueError):
    """A weight file that cannot be read or does not fit the model; the message names the file and keys."""


def read_state_dict(path: str | Path) -> dict[str, Tensor]:
    """Read a state dict from ``.safetensors`` or a ``.pth``/``.pt`` file (no unpickling of code)."""
    path = Path(path)
    if not path.is_file():
        raise WeightFileError(f"{path}: no such weight file")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path), device="cpu")
        else:
            state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # any reader failure becomes one clear error naming the file
        raise WeightFileError(f"{path}: cannot read weights ({reason(exc)}); expected a state dict saved by "
                              "torch.save(model.state_dict()) or safetensors") from exc
    # checkpoints often wrap the weights: {"state_dict": {...}} or {"r3m": {...}} (R3M's own files)
    if isinstance(state, dict) and not any(isinstance(v, Tensor) for v in state.values()):
        inner = [v for v in state.values() if isinstance(v, dict) and any(isinstance(t, Tensor) for t in v.values())]
        if len(inner) == 1:
            state = inner[0]
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise WeightFileError(f"{path}: holds a {type(state).__name__}, not a state dict of named tensors")
    return {k: v for k, v in state.items() if isinstance(v, Tensor)}
