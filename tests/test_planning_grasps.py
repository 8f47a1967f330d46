"""The rotation filter from R_D's grasp outcomes: attempts counted while nothing is held, held rates per rotation,
proposals with a rotation that rarely holds given another, everything else of them kept."""

import numpy as np
import pytest
import torch

from swim import actions as A
from swim.planning.config import PlanningConfig
from swim.planning.grasps import RotationPrior, grasp_attempts, rotation_key, rotation_set

ROLLS = A.ROTATION_VALUES


def episode(roll: float, held_at: int | None, n0: int = 3, n1: int = 2) -> tuple[np.ndarray, list[str]]:
    """n0 mode-0 actions at ``roll`` (the first ``held_at`` of them fail, then one holds), then n1 Cartesian ones."""
    rng = np.random.default_rng(0)
    acts = A.affordance(rng.random((n0, 2)).astype(np.float32), np.full(n0, 0.8, np.float32),
                        np.tile(np.array([roll, 0.0], np.float32), (n0, 1)))
    acts = np.concatenate([acts, A.sample_cartesian(rng, n1)])
    outs = ["grasp_failed" if held_at is None or i < held_at else "ok" for i in range(n0)] + ["ok"] * n1
    return acts, outs


def test_attempts_stop_counting_once_something_is_held():
    acts, outs = episode(ROLLS[1], held_at=1)
    assert grasp_attempts(acts, outs) == [((1, 0), False), ((1, 0), True)]  # the third mode-0 action is a waypoint
    acts, outs = episode(ROLLS[2], held_at=None)
    assert grasp_attempts(acts, outs) == [((2, 0), False)] * 3
    assert rotation_key(np.array([-0.0, -1.5707963])) == (0, 2) and len(rotation_set(A.FRANKA)) == 9
    assert rotation_set(A.STRETCH) == [(0, 0), (1, 0), (2, 0)]


def test_rates_and_the_filter_keep_what_holds():
    data = [episode(ROLLS[0], 0)] * 4 + [episode(ROLLS[1], None)] * 4 + [episode(ROLLS[2], 0), episode(ROLLS[2], None)]
    prior = RotationPrior.from_episodes([a for a, _ in data], [o for _, o in data], A.STRETCH)
    assert prior.rates[(0, 0)] == pytest.approx(5 / 6) and prior.rates[(1, 0)] == pytest.approx(1 / 14)
    assert prior.rates[(2, 0)] == pytest.approx(2 / 6) and prior.attempts == {(0, 0): 4, (1, 0): 12, (2, 0): 4}
    assert prior.allowed(0.5) == [(0, 0)] and prior.allowed(0.3) == [(0, 0), (2, 0)] and len(prior.allowed(0.0)) == 3
    seqs = torch.from_numpy(np.stack([episode(r, 0)[0] for r in (ROLLS[0], ROLLS[1], ROLLS[2]) for _ in range(20)]))
    out = prior.apply(seqs, 0.3, np.random.default_rng(1))
    keys = [rotation_key(out[p, 0, A.ROTATION].numpy()) for p in range(out.shape[0])]
    assert keys[:20] == [(0, 0)] * 20 and keys[40:] == [(2, 0)] * 20  # allowed rotations untouched
    assert set(keys[20:40]) == {(0, 0), (2, 0)} and keys[20:40].count((0, 0)) > keys[20:40].count((2, 0))  # by rate
    mode0 = out[..., 0] == A.MODE_AFFORDANCE
    assert torch.equal(out[:, :3, A.ROTATION], out[:, :1, A.ROTATION].expand(-1, 3, -1))  # one rotation per grasp sequence
    assert torch.equal(out[..., 3:], seqs[..., 3:]) and torch.equal(out[~mode0], seqs[~mode0])  # nothing else moves
    assert torch.equal(prior.apply(seqs, 0.0, np.random.default_rng(1)), seqs)
    with pytest.raises(ValueError, match="rotation_floor"):
        PlanningConfig(rotation_floor=1.5)
