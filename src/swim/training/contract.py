"""What every trained part (G, W) shares: ``train(config, data, out) -> TrainResult``, ``load(dir) -> (model, config)``,
one resume check and one error for a run that cannot start or resume as asked.

A part's ``train`` writes ``out/checkpoint`` (config.json, model.safetensors, state.pt), ``out/metrics.jsonl`` and
``out/tb``; rerunning it with the same config resumes from the checkpoint. Its ``load`` reads a training output
folder or its ``checkpoint/`` and returns the model in eval mode with the config it was trained with.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import torch

from swim.config import Config
from swim.errors import SwimError
from swim.training import checkpoint

CHECKPOINT = "checkpoint"


class TrainingError(SwimError, ValueError):
    """A run that cannot start or resume as asked; the message says why and what to do."""


@dataclass
class TrainResult:
    """What a part's ``train`` returns."""

    step: int  # optimiser steps done in all
    metrics: dict[str, float]  # the last logged window's means, ``train/...`` keys
    out: Path
    model: torch.nn.Module
    precision: dict[str, Any]  # the precision used (swim.nn.precision.choice: requested, resolved, why)


def checkpoint_dir(directory: str | Path) -> Path:
    """The checkpoint folder of ``directory``: itself when it holds one, else its ``checkpoint/`` when there is one
    (complete or not: a load then names the file its ``checkpoint/`` lacks, not ``directory``), else itself."""
    path = Path(directory)
    return path / CHECKPOINT if not checkpoint.exists(path) and (path / CHECKPOINT).is_dir() else path


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def check_resumable(saved: Config, config: Config, path: Path, may_change: Iterable[str]) -> None:
    """Raise TrainingError unless ``config`` equals the checkpoint's ``saved`` config in every field but the dotted
    names in ``may_change`` (how long to train, how often to log)."""
    free = set(may_change)
    a, b = _flat(saved.to_dict()), _flat(config.to_dict())
    diff = sorted(k for k in a.keys() | b.keys() if k not in free and a.get(k) != b.get(k))
    if diff:
        raise TrainingError(
            f"{path}: holds a run with other settings (differs in {', '.join(diff)}); rerun with the same preset/--set "
            f"(only {', '.join(sorted(free))} may change) or pick a new --out")
