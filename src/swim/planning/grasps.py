"""What R_D's grasp attempts say about the grasp rotations of a task: a filter on proposals' rotations.

Every mode-0 action taken while nothing is held is a grasp attempt, and its step outcome says whether the
gripper then held something (``ok``) or not (``grasp_failed``, ``unreachable``): what a real robot knows from
its gripper and its IK, with no task reward. Per rotation of the robot's set the attempts give a held rate
(Laplace-smoothed, (held + 1) / (attempts + 2)). Rotations that hold at under ``floor`` times the best rate
(the can's tab takes only one roll of the Stretch's three; a knife flat on a board cannot be gripped from
straight above) are replaced in a proposal by a draw from the others, weighted by their rates, for all of its
mode-0 actions; the rest of the proposal (pixels, depths, motion) is kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from swim import actions as A

_VALUES = np.asarray(A.ROTATION_VALUES, dtype=np.float64)


def rotation_key(rotation: np.ndarray) -> tuple[int, int]:
    """(roll, pitch) -> their indices in :data:`swim.actions.ROTATION_VALUES` (the nearest value)."""
    r = np.asarray(rotation, dtype=np.float64).reshape(2)
    return int(np.abs(_VALUES - r[0]).argmin()), int(np.abs(_VALUES - r[1]).argmin())


def rotation_set(spec: A.RobotActionSpec) -> list[tuple[int, int]]:
    """The robot's rotations as index pairs (9 for the Franka's roll x pitch, 3 for the Stretch's roll)."""
    rolls = range(len(_VALUES)) if "roll" in spec.rotation_axes else [0]
    pitches = range(len(_VALUES)) if "pitch" in spec.rotation_axes else [0]
    return list(itertools.product(rolls, pitches))


def grasp_attempts(actions: np.ndarray, outcomes: Sequence[str]) -> list[tuple[tuple[int, int], bool]]:
    """The grasp attempts of one episode, (T, 9) actions and their T step outcomes: (rotation, held) each."""
    out, holding = [], False
    for a, o in zip(np.asarray(actions), outcomes):
        if int(a[A.MODE_COLUMN]) == A.MODE_AFFORDANCE and not holding:
            holding = str(o) == "ok"
            out.append((rotation_key(a[A.ROTATION]), holding))
    return out


@dataclass(frozen=True)
class RotationPrior:
    """Held rates of a task's grasp rotations, measured on R_D: ``rates`` {rotation: rate}, ``attempts``."""

    rates: dict[tuple[int, int], float]
    attempts: dict[tuple[int, int], int]

    @classmethod
    def from_episodes(cls, actions: Sequence[np.ndarray], outcomes: Sequence[Sequence[str]],
                      spec: A.RobotActionSpec) -> "RotationPrior":
        """From each episode's (T, 9) actions and T step outcomes; rotations never tried get rate 1/2."""
        held = {r: 0 for r in rotation_set(spec)}
        tried = dict(held)
        for acts, outs in zip(actions, outcomes):
            for r, ok in grasp_attempts(acts, outs):
                if r in tried:
                    tried[r] += 1
                    held[r] += ok
        return cls({r: (held[r] + 1) / (tried[r] + 2) for r in tried}, tried)

    def allowed(self, floor: float) -> list[tuple[int, int]]:
        """The rotations that hold at least ``floor`` times as often as the best one."""
        best = max(self.rates.values())
        return [r for r, p in self.rates.items() if p >= floor * best]

    def apply(self, seqs: Tensor, floor: float, rng: np.random.Generator) -> Tensor:
        """(P, L, 9) proposals with every sequence whose first grasp's rotation is not :meth:`allowed` given a
        rotation drawn from the allowed ones (weighted by rate) on all its mode-0 actions; a new tensor."""
        keep = self.allowed(floor)
        weights = np.array([self.rates[r] for r in keep])
        out = seqs.clone()
        mode0 = out[..., A.MODE_COLUMN] == A.MODE_AFFORDANCE  # (P, L)
        first = out[torch.arange(out.shape[0]), mode0.float().argmax(dim=1), A.ROTATION].double().numpy()  # (P, 2)
        index = np.abs(first[:, :, None] - _VALUES).argmin(-1)  # (P, 2): rotation_key of each first grasp
        allowed = np.zeros((len(_VALUES), len(_VALUES)), bool)
        allowed[tuple(np.array(keep).T)] = True
        swap = np.flatnonzero(mode0.any(dim=1).numpy() & ~allowed[index[:, 0], index[:, 1]])
        new = np.array(keep)[rng.choice(len(keep), size=len(swap), p=weights / weights.sum())]  # (S, 2) indices
        rotations = torch.from_numpy(_VALUES[new]).to(out.dtype)  # (S, 2)
        for p, rot in zip(swap.tolist(), rotations):
            out[p, mode0[p], A.ROTATION] = rot
        return out
