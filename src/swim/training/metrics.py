"""Metrics as flat dicts with slash-named keys (``train/loss/kl``), written to ``metrics.jsonl`` and TensorBoard."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Mapping

from swim.atomic import atomic_write_text
from swim.errors import NonFiniteError


class WindowMeans:
    """Means of named scalars over a logging window: :meth:`add` once a step, :meth:`means` at a logging step (then the
    window starts anew), with ``<rate_key>`` the samples per second over the window (``per_step`` samples a step)."""

    def __init__(self, rate_key: str, per_step: int) -> None:
        self.rate_key, self.per_step = rate_key, int(per_step)
        self.sums: dict[str, float] = {}
        self.count, self.tick = 0, time.perf_counter()

    def add(self, values: Mapping[str, float]) -> None:
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + float(v)
        self.count += 1

    def means(self, **extra: float) -> dict[str, float]:
        now = time.perf_counter()
        out = {k: v / self.count for k, v in self.sums.items()}
        out.update(extra)
        out[self.rate_key] = self.count * self.per_step / max(now - self.tick, 1e-9)
        self.sums, self.count, self.tick = {}, 0, now
        return out


class MetricsWriter:
    """Appends ``{"step": s, key: value, ...}`` lines to ``DIR/metrics.jsonl`` and events to ``DIR/tb``.

    On resume from step ``s``, lines logged after ``s`` by the interrupted run are dropped first, so the
    log reads as if the run was never stopped.
    """

    def __init__(self, directory: str | Path, *, resume_step: int | None = None, tensorboard: bool = True, enabled: bool = True) -> None:
        self.dir = Path(directory)
        self.enabled = enabled
        self.path = self.dir / "metrics.jsonl"
        self._tb = None
        if not enabled:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        if resume_step is not None and self.path.exists():
            kept = [line for line in self.path.read_text(errors="replace").splitlines() if _step(line) <= resume_step]
            atomic_write_text(self.path, "".join(line + "\n" for line in kept))
        elif resume_step is None and self.path.exists():
            self.path.unlink()
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.dir / "tb"), purge_step=resume_step)

    def write(self, step: int, metrics: Mapping[str, float]) -> None:
        if not self.enabled:
            return
        clean = {k: float(v) for k, v in metrics.items()}
        bad = [k for k, v in clean.items() if not math.isfinite(v)]
        with open(self.path, "a") as fh:
            fh.write(json.dumps({"step": int(step), **clean}, sort_keys=True) + "\n")
        if self._tb is not None:
            for key, value in clean.items():
                self._tb.add_scalar(key, value, step)
        if bad:
            raise NonFiniteError(f"non-finite metrics at step {step}: {bad}; lower the learning rate or check the data")

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def log_progress(step: int, steps: int, every: int, window: WindowMeans, metrics: MetricsWriter, bar: Any,
                 task: Any, lr: float, digits: int = 3) -> dict[str, float] | None:
    """Every ``every`` steps and at the last one: ``window``'s means (with ``train/lr``) written to ``metrics`` and
    shown as the progress ``bar``'s status, and returned; between, the bar advances and None is returned."""
    if step % every == 0 or step == steps:
        means = window.means(**{"train/lr": lr})
        metrics.write(step, means)
        bar.update(task, completed=step, status=f"loss {means['train/loss/total']:.{digits}f}")
        return means
    bar.update(task, completed=step)
    return None


def _step(line: str) -> float:
    """The step of a metrics line; infinite for a line a killed run left half written (so it is dropped on resume)."""
    try:
        return float(json.loads(line)["step"])
    except (ValueError, KeyError, TypeError):
        return float("inf")


def read_metrics(directory: str | Path) -> list[dict[str, float]]:
    """All lines of ``DIR/metrics.jsonl``."""
    path = Path(directory) / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
