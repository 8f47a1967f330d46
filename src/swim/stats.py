"""Success statistics: rates with Wilson 95% intervals (of trials run by :mod:`swim.agents.deploy`, pooled by :mod:`swim.eval`)."""

from __future__ import annotations

import math


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate (well behaved at 0 and at n)."""
    if trials <= 0:
        raise ValueError(f"wilson_interval: trials = {trials}; need at least one trial")
    if not 0 <= successes <= trials:
        raise ValueError(f"wilson_interval: successes = {successes} outside 0..{trials}")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # the interval holds p mathematically; clamping keeps it so where rounding puts a bound a hair past p (k = 0 or n)
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def success_summary(outcomes: list[bool]) -> dict[str, float | int | list[float]]:
    """``{"trials", "successes", "success_rate", "ci95"}`` of a list of trial outcomes."""
    n, k = len(outcomes), int(sum(bool(o) for o in outcomes))
    lo, hi = wilson_interval(k, n)
    return {"trials": n, "successes": k, "success_rate": k / n, "ci95": [lo, hi]}


def sign_test(gained: int, lost: int) -> float:
    """Two-sided exact sign test of paired trials (the same worlds under two agents): the chance of a split at least
    as uneven as ``gained`` against ``lost`` if either agent were as likely to win each discordant pair."""
    if gained < 0 or lost < 0:
        raise ValueError(f"sign_test: gained = {gained}, lost = {lost}; counts must be >= 0")
    n = gained + lost
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(gained, lost) + 1)) / 2 ** n
    return min(1.0, 2 * tail)
