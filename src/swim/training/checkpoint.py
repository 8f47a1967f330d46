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
from safetensors.torch import load_model, save_model

from swim.config import Config
from swim.data.atomic import atomic_directory
from swim.training.rng import rng_state, set_rng_state

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
STATE = "state.pt"


class CheckpointError(ValueError):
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


def read_config(path: str | Path, cls: type[Config]) -> Config:
    """The config a checkpoint was trained with."""
    path = Path(path)
    if not (path / CONFIG).exists():
        raise CheckpointError(f"{path}: no {CONFIG}; not a swim checkpoint directory (train one first)")
    return cls.load(path / CONFIG)


def load_weights(path: str | Path, model: torch.nn.Module, *, strict: bool = True) -> None:
    """Load ``model.safetensors`` into ``model`` (shapes must match the config it was built from)."""
    path = Path(path)
    weights = path / WEIGHTS
    if not weights.exists():
        raise CheckpointError(f"{path}: no {WEIGHTS}; the checkpoint is incomplete")
    missing, unexpected = load_model(unwrap(model), str(weights), strict=False)
    if strict and (missing or unexpected):
        raise CheckpointError(
            f"{weights}: weights do not fit the model (missing {sorted(missing)[:5]}, unexpected {sorted(unexpected)[:5]}); "
            "was it trained with another config?"
        )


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
    state = torch.load(path / STATE, weights_only=True, map_location="cpu")
    if optimizer is not None:
        if state.get("optimizer") is None:
            raise CheckpointError(f"{path / STATE}: holds no optimiser state to resume from")
        optimizer.load_state_dict(state["optimizer"])
    if restore_rng:
        set_rng_state(state["rng"])
    return TrainingState(step=int(state["step"]), extra=dict(state.get("extra") or {}))
