"""The issue's bar, slow: each Franka task's oracle succeeds on >= 95% of 50 seeds through the executor."""

from __future__ import annotations

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import pytest

from swim.cli.commands.sim import oracle_stats


@pytest.mark.slow
@pytest.mark.parametrize("task", ["cabinet", "veggies", "knife"])
def test_oracle_succeeds_on_50_seeds(task: str) -> None:
    stats = oracle_stats(task, episodes=50, seed=0)
    assert stats["success_rate"] >= 0.95, stats["failed_seeds"]
