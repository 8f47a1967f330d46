"""Checkpoints as directories: ``config.json``, ``model.safetensors``, ``state.pt`` (optimiser, RNG, step, extra).

Written atomically (a crash while saving leaves the previous checkpoint whole); weights load with
safetensors and the training state with ``torch.load(weights_only=True)``, so no pickled code runs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from safetensors.torch import load_model, save_model

from swim.config import Config
from swim.atomic import atomic_directory
from swim.errors import SwimError, reason
from swim.manifest import check_if_listed, write_manifest
from swim.training.rng import rng_state, set_rng_state

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
STATE = "state.pt"


class CheckpointError(SwimError, ValueError):
    """A checkpoint directory that is missing, incomplete or for another model."""


@dataclass
class TrainingState:
    """What a resumed run needs besides the weights."""

    step: int
    extra: dict[str, Any] = field(default_factory=dict)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside DistributedDataParallel (or the model itself)."""
    return model.module if hasattr(model, "module") and isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


def exists(path: str | Path) -> bool:
    """True when ``path`` holds a complete checkpoint."""
    path = Path(path)
    return all((path / name).exists() for name in (CONFIG, WEIGHTS, STATE))


def save(
    path: str | Path,
    *,
    config: Config,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    step: int = 0,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write a checkpoint directory atomically (RNG states included, for bitwise resume)."""
    state = {
        "step": int(step),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "rng": rng_state(),
        "extra": extra or {},
    }
    with atomic_directory(path) as tmp:
        (tmp / CONFIG).write_text(json.dumps(config.to_dict(), indent=2, sort_keys=True) + "\n")
        save_model(unwrap(model), str(tmp / WEIGHTS))
        torch.save(state, tmp / STATE)
        write_manifest(tmp)


def read_config(path: str | Path, cls: type[Config]) -> Config:
    """The config a checkpoint was trained with."""
    path = Path(path)
    if not (path / CONFIG).exists():
        raise CheckpointError(f"{path}: no {CONFIG}; not a swim checkpoint directory (train one first)")
    return cls.load(path / CONFIG)


def _weights_file(path: Path) -> Path:
    weights = path / WEIGHTS
    if not weights.exists():
        raise CheckpointError(f"{path}: no {WEIGHTS}; the checkpoint is incomplete")
    return weights


def verify_weights(path: str | Path) -> None:
    """Check that ``path/model.safetensors`` is a whole safetensors file (header and sizes), without loading it."""
    weights = _weights_file(Path(path))
    try:
        with safe_open(str(weights), framework="pt") as fh:
            fh.keys()
    except Exception as exc:  # safetensors raises its own SafetensorError (and OSError) for damaged files
        raise CheckpointError(f"{weights}: not a readable safetensors file ({reason(exc)}); it is damaged or "
                              "truncated: copy it again or retrain") from exc


def load_weights(path: str | Path, model: torch.nn.Module, *, strict: bool = True) -> None:
    """Load ``model.safetensors`` into ``model`` (shapes must match the config it was built from)."""
    weights = _weights_file(Path(path))
    try:
        missing, unexpected = load_model(unwrap(model), str(weights), strict=False)
    except Exception as exc:  # a damaged file or a tensor of another shape: either way the file does not fit
        raise CheckpointError(f"{weights}: cannot load the weights ({shape_mismatch(weights, model) or reason(exc)}); "
                              "the file is damaged, truncated or from a model of another config") from exc
    if strict and (missing or unexpected):
        raise CheckpointError(
            f"{weights}: weights do not fit the model (missing {sorted(missing)[:5]}, unexpected {sorted(unexpected)[:5]}); "
            "was it trained with another config?"
        )
    check_if_listed(Path(path))  # after the load, whose errors say more about a damaged header: a flipped byte in the data


def shape_mismatch(weights: str | Path, model: torch.nn.Module) -> str:
    """Which tensors of the safetensors file ``weights`` have another shape than ``model``'s, as a clause naming the
    first (``""`` when none does or the file cannot say): what torch's load error leaves past its first line."""
    try:
        want = {k: tuple(v.shape) for k, v in unwrap(model).state_dict().items()}
        with safe_open(str(weights), framework="pt") as fh:
            found = {k: tuple(fh.get_slice(k).get_shape()) for k in fh.keys()}
    except Exception:  # a damaged file: its own error says more
        return ""
    bad = sorted(k for k in found.keys() & want.keys() if found[k] != want[k])
    if not bad:
        return ""
    k = bad[0]
    return (f"{len(bad)} tensor(s) of another shape, e.g. {k!r}: {list(found[k])} in the file, {list(want[k])} in "
            "the model its config builds")


def read_state(path: str | Path) -> dict[str, Any]:
    """The training state ``state.pt`` of a checkpoint (step, optimiser, RNG, extra), checked for its keys."""
    file = Path(path) / STATE
    if not file.exists():
        raise CheckpointError(f"{path}: no {STATE}; the checkpoint is incomplete")
    try:
        state = torch.load(file, weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a damaged file
        raise CheckpointError(f"{file}: not a readable training state ({reason(exc)}); the checkpoint is damaged") from exc
    if not isinstance(state, dict) or not isinstance(state.get("step"), int) or not isinstance(state.get("rng"), dict) \
            or not isinstance(state.get("extra", {}), dict):
        raise CheckpointError(f"{file}: holds no training state of swim (needs step, rng, optimizer, extra)")
    return state


def load(
    path: str | Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    *,
    restore_rng: bool = True,
) -> TrainingState:
    """Load weights, optimiser and RNG states from a checkpoint directory; returns step and extra."""
    path = Path(path)
    if not exists(path):
        raise CheckpointError(f"{path}: not a complete checkpoint (needs {CONFIG}, {WEIGHTS}, {STATE})")
    load_weights(path, model)
    state = read_state(path)
    try:
        if optimizer is not None:
            if state.get("optimizer") is None:
                raise CheckpointError(f"{path / STATE}: holds no optimiser state to resume from")
            optimizer.load_state_dict(state["optimizer"])
        if restore_rng:
            set_rng_state(state["rng"])
    except CheckpointError:
        raise
    except Exception as exc:  # an optimiser or RNG state of another shape
        raise CheckpointError(f"{path / STATE}: does not fit this run ({reason(exc)}); the checkpoint is damaged "
                              "or from another config") from exc
    return TrainingState(step=int(state["step"]), extra=dict(state.get("extra") or {}))
