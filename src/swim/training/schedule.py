"""The learning-rate schedule G and the detector train with."""

from __future__ import annotations

import math


def warmup_cosine(step: int, steps: int, lr: float, floor: float) -> float:
    """``lr`` at ``step`` of ``steps``: a linear warm-up over 5% of the steps, then cosine decay to ``floor`` x ``lr``."""
    warm = max(1, steps // 20)
    if step < warm:
        return lr * (step + 1) / warm
    frac = (step - warm) / max(1, steps - warm)
    return lr * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, frac))))
