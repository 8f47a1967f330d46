"""The cross-entropy method (CEM) over hybrid action sequences, as an optimiser of a black-box objective.

``objective(action_seqs (N, L, 9)) -> scores (N,)`` is maximised. The population starts from given
proposals (the paper: 1400 from a GMM, 600 from the affordance model). Each iteration keeps the best
``num_elites`` sequences seen so far (previous elites compete with the new samples, so the best score never
drops) and samples a new population from Gaussians refitted to the elites:

* the discrete entries are never averaged: every new sequence copies the mode pattern (mode per step)
  of an elite chosen uniformly (its *parent*), so sequences stay well-formed (3-4 affordance steps then
  Cartesian ones), its Cartesian steps' grip commands, and its rotations, each redrawn uniformly from the
  robot's set with probability ``rotation_explore``;
* for each step t and mode m, one Gaussian per continuous entry is fitted to the elites whose step t has
  mode m, over the entries that mode uses (mode 0: pixel, depth; mode 1: the delta); with ``groups``
  (e.g. which proposal set each initial proposal came from) one set of Gaussians per group, fitted to
  that group's elites, and a sample uses its parent's group: a mixture instead of one Gaussian that
  averages sequences of different origins into hybrids;
* samples are projected onto valid actions: pixels clipped to 0..1, depth to the robot's range,
  deltas to its per-axis limit, rotations snapped to the robot's set {0, -pi/4, -pi/2}, grip commands rounded to
  -1, 0 or 1 (where the bounds allow them), unused entries 0.

Every evaluated sequence carries the index of the initial proposal it descends from (``origin``), so a
caller can tell which proposal set (GMM or G) the plan came from.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import torch
from torch import Tensor

from swim import actions as A
from swim.errors import SwimError
from swim.planning.config import PlanningConfig

Objective = Callable[[Tensor], Tensor]

# continuous entries whose refitted std gets the floor ``min_std``; rotations are discrete and inherited
_FLOORED = (A.PIXEL, A.DEPTH, A.DELTA)


class PlanningError(SwimError, ValueError):
    """Invalid planner input (proposals of the wrong shape, an objective that returns bad scores)."""


@dataclass(frozen=True)
class ActionBounds:
    """What makes an action valid for one robot: depth range (m), per-axis delta limit (m), rotation axes, and
    whether its Cartesian steps may command the gripper."""

    depth_range: tuple[float, float] = A.FRANKA.depth_range
    max_delta: float = A.FRANKA.max_delta
    rotation_mask: tuple[bool, bool] = (True, True)
    rotation_values: tuple[float, ...] = A.ROTATION_VALUES
    #: whether Cartesian steps carry grip commands (the Cartesian agent's: :data:`swim.actions.GRIP_VALUES`); else
    #: their grip entry is 0, the gripper kept
    grip: bool = False

    @classmethod
    def for_robot(cls, spec: A.RobotActionSpec | str, grip: bool = False) -> "ActionBounds":
        spec = A.spec_for(spec) if isinstance(spec, str) else spec
        mask = tuple(bool(b) for b in spec.rotation_mask)
        return cls(depth_range=tuple(spec.depth_range), max_delta=float(spec.max_delta), rotation_mask=mask, grip=grip)  # type: ignore[arg-type]

    def limits(self, dtype: torch.dtype, device: torch.device | str) -> tuple[Tensor, Tensor]:
        """Per-entry lower and upper bounds (9,) (rotations are snapped separately: unbounded here)."""
        inf = float("inf")
        d = self.max_delta
        lo = torch.full((A.DIM,), -inf, dtype=dtype, device=device)
        hi = torch.full((A.DIM,), inf, dtype=dtype, device=device)
        for part, low, high in ((A.MODE, 0.0, 1.0), (A.PIXEL, 0.0, 1.0), (A.DEPTH, *self.depth_range), (A.DELTA, -d, d)):
            lo[part], hi[part] = low, high
        return lo, hi

    def used_mask(self, modes: Tensor) -> Tensor:
        """(..., 9) bool: entries that actions of ``modes`` (...,) in {0, 1} use (the mode entry included)."""
        m0, m1 = torch.from_numpy(A.mode_columns(self.rotation_mask, self.grip)).to(modes.device)
        return torch.where((modes == A.MODE_AFFORDANCE)[..., None], m0, m1)


def project(seqs: Tensor, bounds: ActionBounds) -> Tensor:
    """Valid actions nearest to ``seqs`` (..., 9): mode rounded to 0/1, rotations snapped, grip commands rounded,
    pixels, depth and deltas clipped, entries the mode does not use set to 0. Returns a new tensor."""
    if seqs.shape[-1] != A.DIM:
        raise PlanningError(f"action sequences have shape {tuple(seqs.shape)}; the last dimension must be {A.DIM}")
    lo, hi = bounds.limits(seqs.dtype, seqs.device)
    out = torch.maximum(torch.minimum(seqs, hi), lo)  # one pass for mode, pixels, depth, deltas
    out[..., A.MODE_COLUMN] = out[..., A.MODE_COLUMN].round()
    values = torch.tensor(bounds.rotation_values, dtype=out.dtype, device=out.device)
    out[..., A.ROTATION] = values[(seqs[..., A.ROTATION, None] - values).abs().argmin(dim=-1)]
    if bounds.grip:  # a Cartesian step's grip command shares the roll entry: rounded, not snapped to a rotation
        grip = seqs[..., A.GRIP_COLUMN].clamp(-1.0, 1.0).round() + 0.0
        out[..., A.GRIP_COLUMN] = torch.where(out[..., A.MODE_COLUMN] == A.MODE_CARTESIAN, grip, out[..., A.GRIP_COLUMN])
    # without grip commands the used mask drops the entry: a GMM over sequences of 3 and 4 grasp steps mixes rotations
    # into the Cartesian steps' roll entry
    return torch.where(bounds.used_mask(out[..., A.MODE_COLUMN]), out, torch.zeros((), dtype=out.dtype, device=out.device))


@dataclass
class CEMResult:
    """Outcome of :func:`cem`. ``plan`` (L, 9) is the best sequence evaluated; per-iteration lists have one
    entry per CEM iteration (iteration 0 scores the initial proposals)."""

    plan: Tensor
    score: float
    origin: int  # index of the initial proposal the plan descends from
    elites: Tensor  # (K, L, 9), best first
    elite_scores: Tensor  # (K,)
    elite_origins: Tensor  # (K,) int64
    best_per_iteration: list[float] = field(default_factory=list)
    mean_per_iteration: list[float] = field(default_factory=list)  # mean score of the population evaluated
    elite_mean_per_iteration: list[float] = field(default_factory=list)
    evaluations: int = 0
    seconds: float = 0.0

    def diagnostics(self) -> dict[str, object]:
        """Flat JSON-able summary (slash-named keys)."""
        return {
            "cem/score": self.score,
            "cem/origin": self.origin,
            "cem/evaluations": self.evaluations,
            "cem/seconds": self.seconds,
            "cem/best_per_iteration": list(self.best_per_iteration),
            "cem/mean_per_iteration": list(self.mean_per_iteration),
            "cem/elite_mean_per_iteration": list(self.elite_mean_per_iteration),
        }


def evaluate(objective: Objective, seqs: Tensor, chunk: int = 0) -> Tensor:
    """Scores (N,) float32 of ``seqs`` (N, L, 9), in chunks of ``chunk`` sequences (0 = all at once)."""
    n = seqs.shape[0]
    step = n if chunk <= 0 else chunk
    parts = []
    for i in range(0, n, step):
        part = seqs[i : i + step]
        scores = objective(part)
        if not isinstance(scores, Tensor) or scores.shape != (part.shape[0],):
            got = tuple(scores.shape) if isinstance(scores, Tensor) else type(scores).__name__
            raise PlanningError(f"objective returned {got} for {part.shape[0]} sequences; it must return scores of shape (N,)")
        parts.append(scores.float())
    scores = torch.cat(parts)
    bad = int((~torch.isfinite(scores)).sum())
    if bad:
        raise PlanningError(f"objective returned non-finite scores for {bad} of {n} sequences (NaN or inf in the model?)")
    return scores


def refit(elites: Tensor, bounds: ActionBounds, min_std: float) -> tuple[Tensor, Tensor]:
    """Per-(mode, step, entry) Gaussians fitted to ``elites`` (K, L, 9): mean and std of shape (2, L, 9).

    Entry (m, t, d) is fitted to the elites whose step t has mode m; it is 0 where no elite has that mode
    (no sample is drawn there, as samples copy an elite's mode pattern) and for entries mode m does not use.
    Rotation entries are fitted too (for diagnostics) but samples inherit them from their parent.
    """
    modes = elites[..., A.MODE_COLUMN].round()
    means, stds = [], []
    floor = torch.zeros(A.DIM, dtype=elites.dtype, device=elites.device)
    for part in _FLOORED:
        floor[part] = min_std
    for m in A.MODES:
        w = (modes == m).to(elites.dtype)[..., None]  # (K, L, 1)
        count = w.sum(0).clamp_min(1.0)
        mean = (w * elites).sum(0) / count
        var = (w * (elites - mean) ** 2).sum(0) / count
        used = bounds.used_mask(torch.full(elites.shape[1:2], m, device=elites.device)).to(elites.dtype)
        present = (w.sum(0) > 0).to(elites.dtype)
        std = torch.maximum(var.sqrt(), floor) * used * present
        means.append(mean * used)
        stds.append(std)
    return torch.stack(means), torch.stack(stds)


def refit_groups(elites: Tensor, groups: Tensor, num_groups: int, bounds: ActionBounds, min_std: float) -> tuple[Tensor, Tensor]:
    """:func:`refit` per group: mean and std (G, 2, L, 9), group g fitted to the elites with ``groups == g``
    (zeros for a group without elites: no parent, no sample)."""
    out = [refit(elites[groups == g], bounds, min_std) if bool((groups == g).any())
           else (torch.zeros(2, *elites.shape[1:], dtype=elites.dtype, device=elites.device),) * 2 for g in range(num_groups)]
    return torch.stack([m for m, _ in out]), torch.stack([s for _, s in out])


def sample(
    elites: Tensor, mean: Tensor, std: Tensor, n: int, bounds: ActionBounds, generator: torch.Generator,
    elite_groups: Tensor | None = None, rotation_explore: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """``n`` new sequences (n, L, 9) and the elite each descends from (n,) int64.

    ``mean``/``std`` are (2, L, 9), or (G, 2, L, 9) per group with ``elite_groups`` (K,) giving each elite's."""
    k, L, _ = elites.shape
    parents = torch.randint(k, (n,), generator=generator, device=elites.device)
    modes = elites[parents, :, 0].round().long()  # (n, L)
    steps = torch.arange(L, device=elites.device).expand(n, L)
    if mean.ndim == 4:
        g = elite_groups[parents][:, None].expand(n, L)
        mu, sigma = mean[g, modes, steps], std[g, modes, steps]  # (n, L, 9)
    else:
        mu, sigma = mean[modes, steps], std[modes, steps]
    noise = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
    seqs = mu + sigma * noise
    seqs[..., A.MODE_COLUMN] = modes.to(seqs.dtype)
    rot = elites[parents][..., A.ROTATION].clone()
    if rotation_explore > 0:
        values = torch.tensor(bounds.rotation_values, dtype=rot.dtype, device=rot.device)
        redraw = torch.rand(rot.shape, generator=generator, device=rot.device) < rotation_explore
        redraw &= (modes == A.MODE_AFFORDANCE)[..., None]  # a Cartesian step's roll entry is its grip command
        pick = values[torch.randint(len(values), rot.shape, generator=generator, device=rot.device)]
        rot = torch.where(redraw, pick, rot)
    seqs[..., A.ROTATION] = rot
    return project(seqs, bounds), parents


def cem(
    objective: Objective,
    proposals: Tensor,
    bounds: ActionBounds,
    *,
    iterations: int = 3,
    num_elites: int = 200,
    population: int | None = None,
    min_std: float = 1e-3,
    momentum: float = 0.0,
    chunk: int = 0,
    generator: torch.Generator | None = None,
    groups: Tensor | None = None,
    rotation_explore: float = 0.0,
) -> CEMResult:
    """Maximise ``objective`` over action sequences, starting from ``proposals`` (P, L, 9).

    Iteration 0 scores the (projected) proposals; each further iteration scores ``population`` (default P)
    sequences sampled from the refitted elites, so ``iterations`` x P objective evaluations in all.
    ``groups`` (P,) int64: a group per proposal (refits per group, see the module docstring); None = one.
    """
    if proposals.ndim != 3 or proposals.shape[-1] != A.DIM or proposals.shape[0] < 1 or proposals.shape[1] < 1:
        raise PlanningError(
            f"proposals have shape {tuple(proposals.shape)}; expected (P, L, {A.DIM}) with P, L >= 1 "
            "(build them with swim.planning.proposals)"
        )
    if iterations < 1:
        raise PlanningError(f"iterations = {iterations}; CEM needs at least 1")
    generator = generator if generator is not None else torch.Generator(device=proposals.device).manual_seed(0)
    population = population or proposals.shape[0]
    start = time.perf_counter()
    result = CEMResult(plan=proposals[0], score=float("-inf"), origin=0, elites=proposals[:0], elite_scores=torch.empty(0),
                       elite_origins=torch.empty(0, dtype=torch.long))
    if groups is not None and tuple(groups.shape) != (proposals.shape[0],):
        raise PlanningError(f"groups have shape {tuple(groups.shape)}; expected ({proposals.shape[0]},), one per proposal")
    with torch.inference_mode():
        seqs = project(proposals.float(), bounds)
        origins = torch.arange(seqs.shape[0], device=seqs.device)
        group_of = None if groups is None else groups.to(seqs.device, torch.long)
        num_groups = 0 if group_of is None else int(group_of.max()) + 1
        elites, elite_scores, elite_origins = seqs[:0], torch.empty(0, device=seqs.device), origins[:0]
        mean = std = None
        for it in range(iterations):
            if it > 0:
                elite_groups = None if group_of is None else group_of[elite_origins]
                if elite_groups is None:
                    new_mean, new_std = refit(elites, bounds, min_std)
                else:
                    new_mean, new_std = refit_groups(elites, elite_groups, num_groups, bounds, min_std)
                if mean is not None and momentum > 0:
                    new_mean = momentum * mean + (1 - momentum) * new_mean
                    new_std = momentum * std + (1 - momentum) * new_std
                mean, std = new_mean, new_std
                seqs, parents = sample(elites, mean, std, population, bounds, generator, elite_groups, rotation_explore)
                origins = elite_origins[parents]
            scores = evaluate(objective, seqs, chunk).to(seqs.device)
            result.evaluations += seqs.shape[0]
            result.mean_per_iteration.append(float(scores.mean()))
            pool = torch.cat([elites, seqs])
            pool_scores = torch.cat([elite_scores, scores])
            pool_origins = torch.cat([elite_origins, origins])
            top = torch.topk(pool_scores, min(num_elites, pool.shape[0])).indices
            elites, elite_scores, elite_origins = pool[top], pool_scores[top], pool_origins[top]
            result.best_per_iteration.append(float(elite_scores[0]))
            result.elite_mean_per_iteration.append(float(elite_scores.mean()))
    result.plan, result.score, result.origin = elites[0].clone(), float(elite_scores[0]), int(elite_origins[0])
    result.elites, result.elite_scores, result.elite_origins = elites.clone(), elite_scores.clone(), elite_origins.clone()
    result.seconds = time.perf_counter() - start
    return result


def plan(objective: Objective, proposals: Tensor, bounds: ActionBounds, config: PlanningConfig,
         groups: Tensor | None = None) -> CEMResult:
    """:func:`cem` with the iterations, elites, std floor, momentum, chunking, threads, seed and rotation
    exploration of ``config``; ``groups`` are used when ``config.refit`` is ``per_source``."""
    generator = torch.Generator(device=proposals.device).manual_seed(config.seed)
    with torch_threads(config.threads):
        return cem(
            objective,
            proposals,
            bounds,
            iterations=config.iterations,
            num_elites=config.num_elites,
            population=config.population,
            min_std=config.min_std,
            momentum=config.momentum,
            chunk=config.chunk,
            generator=generator,
            groups=groups if config.refit == "per_source" else None,
            rotation_explore=config.rotation_explore,
        )


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch intra-op threads (0: unchanged), restoring the previous count."""
    if n <= 0:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
