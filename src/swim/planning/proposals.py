"""Initial CEM proposals: a GMM fitted to the robot data's best trajectories for the goal (paper Alg. 2, line 4).

Trajectories of R_D are ranked by the cosine distance of their frames' features to the goal image's
features (the best frame the cut plan reaches by default, or its last); the action sequences of the top
ones, cut or padded to the plan length, are flattened to (L * 9,) vectors and Gaussian mixtures (2
components, diagonal covariances: there are far fewer trajectories than dimensions) are fitted to them,
one per pattern of modes (a sequence of 3 affordance steps and one of 4 are never averaged entry by
entry). Samples are projected onto valid actions (:func:`swim.planning.cem.project`): modes rounded,
rotations snapped, pixels, depth and deltas clipped.

**Frame** (``frame="base"``, the default when cameras are known): a mode-0 action's pixel and depth
mean a 3-D point only in the camera it was recorded with, and every world moves the camera a little, so
the (u, v, depth) of each trajectory are deprojected with its episode's own intrinsics and extrinsics into
the robot's base frame, the mixture is fitted there, and samples are projected into the current camera.
``frame="pixel"`` fits the raw numbers (for data whose cameras are unknown).

**Anchors**: a sample can be re-anchored on a given grasp point (e.g. one of G's on the current image):
its grasp moves there and its later mode-0 waypoints move with it, so what R_D knows about rotation and
motion after the grasp is kept while the grasp follows the object in the current view.

Sequences shorter than the plan length are padded with zero-delta Cartesian actions (the robot stays
put), so a padded plan does what the recorded one did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from sklearn.mixture import GaussianMixture
from torch import Tensor

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics, deproject
from swim.features.base import cosine_distance
from swim.planning.cem import ActionBounds, PlanningError, project
from swim.planning.config import PlanningConfig


def trajectory_goal_distances(goal: Tensor, frame_features: Sequence[Tensor], rank_by: str = "best",
                              horizon: int | None = None) -> Tensor:
    """Goal distance (E,) of each trajectory: the min (``best``) or the last (``last``) cosine distance of its
    frames' features (T_i + 1, F) to the goal features (F,); with ``horizon`` only the frames that the first
    ``horizon`` actions reach count (those a plan cut to that length replays)."""
    if rank_by not in ("best", "last"):
        raise PlanningError(f"rank_by = {rank_by!r}; choose 'best' or 'last'")
    if not frame_features:
        raise PlanningError("no trajectories to rank: R_D is empty; collect episodes first with `swim collect`")
    out = []
    for i, feats in enumerate(frame_features):
        if feats.ndim != 2 or feats.shape[0] < 1 or feats.shape[1] != goal.shape[-1]:
            raise PlanningError(f"trajectory {i}: frame features of shape {tuple(feats.shape)}, expected (T, {goal.shape[-1]})")
        if horizon is not None:
            feats = feats[: horizon + 1]
        d = cosine_distance(feats, goal.reshape(1, -1))
        out.append(d.min() if rank_by == "best" else d[-1])
    return torch.stack(out)


def rank_trajectories(goal: Tensor, frame_features: Sequence[Tensor], rank_by: str = "best",
                      horizon: int | None = None) -> tuple[Tensor, Tensor]:
    """Trajectory indices, closest to the goal first (E,) int64, and their distances (E,)."""
    d = trajectory_goal_distances(goal, frame_features, rank_by, horizon)
    order = torch.argsort(d, stable=True)
    return order, d[order]


def fit_length(actions: np.ndarray, length: int) -> np.ndarray:
    """(T, 9) actions cut or padded to (length, 9); padding is zero-delta Cartesian actions."""
    actions = np.asarray(actions, dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != A.DIM:
        raise PlanningError(f"actions of shape {actions.shape}; expected (T, {A.DIM})")
    if actions.shape[0] >= length:
        return actions[:length].copy()
    pad = A.cartesian(np.zeros((length - actions.shape[0], 3), dtype=np.float32))
    return np.concatenate([actions, pad], axis=0)


@dataclass(frozen=True)
class View:
    """The camera a trajectory was recorded with, or the one a plan is made for."""

    intrinsics: Intrinsics
    extrinsics: Extrinsics


def to_base_frame(seqs: np.ndarray, views: Sequence[View]) -> np.ndarray:
    """(K, L, 9) actions with each mode-0 action's (u, v, depth) replaced by its base-frame point (x, y, z),
    deprojected with sequence k's view ``views[k]``."""
    out = np.array(seqs, dtype=np.float64)
    for k, view in enumerate(views):
        m0 = out[k, :, A.MODE_COLUMN] == A.MODE_AFFORDANCE
        out[k, m0, A.PIXEL_DEPTH] = deproject(out[k, m0, A.PIXEL], out[k, m0, A.DEPTH_COLUMN], view.intrinsics,
                                              view.extrinsics)
    return out


def to_view(seqs: np.ndarray, view: View, depth_range: tuple[float, float]) -> np.ndarray:
    """Inverse of :func:`to_base_frame` for one camera: mode-0 base-frame points (x, y, z) -> (u, v, depth),
    points off the image moved onto its border and depths into ``depth_range`` (valid actions)."""
    out = np.array(seqs, dtype=np.float64)
    m0 = out[..., A.MODE_COLUMN].round() == A.MODE_AFFORDANCE
    T = view.extrinsics.T_cam_base
    cam = out[m0, A.PIXEL_DEPTH] @ T[:3, :3].T + T[:3, 3]
    z = np.clip(cam[:, 2], *depth_range)
    intr = view.intrinsics
    u = (cam[:, 0] / z * intr.fx + intr.cx) / intr.width
    v = (cam[:, 1] / z * intr.fy + intr.cy) / intr.height
    edge = np.nextafter(1.0, 0.0)  # a pixel exactly on the right / bottom border would index past the image
    out[m0, A.PIXEL_DEPTH] = np.stack([np.clip(u, 0.0, edge), np.clip(v, 0.0, edge), z], -1)
    return out


def anchor(seqs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Base-frame sequences (n, L, 9) (:func:`to_base_frame`) moved so that each one's first mode-0 action (its
    grasp) is at ``points[i]`` (n, 3); its later mode-0 waypoints move by the same offset, deltas stay."""
    out = np.array(seqs, dtype=np.float64)
    for seq, point in zip(out, np.asarray(points, np.float64)):
        m0 = np.flatnonzero(seq[:, A.MODE_COLUMN] == A.MODE_AFFORDANCE)
        if len(m0):
            seq[m0, A.PIXEL_DEPTH] += point - seq[m0[0], A.PIXEL_DEPTH]
    return out


@dataclass
class TrajectoryGMM:
    """Gaussian mixtures over flattened (L, 9) action sequences, one per pattern of modes, weighted by how
    many sequences have the pattern; in the base frame when views are given (module docstring)."""

    components: int = 2
    reg_covar: float = 1e-6
    seed: int = 0

    def fit(self, seqs: np.ndarray, views: Sequence[View] | None = None) -> "TrajectoryGMM":
        """Fit to ``seqs`` (K, L, 9), recorded with ``views`` (K) (None: in raw pixel coordinates)."""
        seqs = np.asarray(seqs, dtype=np.float64)
        if seqs.ndim != 3 or seqs.shape[-1] != A.DIM or seqs.shape[0] < 1:
            raise PlanningError(f"GMM: sequences of shape {seqs.shape}; expected (K >= 1, L, {A.DIM})")
        if views is not None and len(views) != len(seqs):
            raise PlanningError(f"GMM: {len(views)} views for {len(seqs)} sequences")
        self.length, self.in_base = seqs.shape[1], views is not None
        data = to_base_frame(seqs, views) if views is not None else seqs
        patterns = seqs[..., A.MODE_COLUMN].round().astype(np.int64)
        self.groups = []  # (count, weights (c,), means (c, L*9), stds (c, L*9))
        for pattern in np.unique(patterns, axis=0):
            members = data[(patterns == pattern).all(1)].reshape(-1, self.length * A.DIM)
            self.groups.append((len(members), *self._fit_group(members)))
        return self

    def _fit_group(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if len(flat) == 1:  # sklearn needs 2 samples: one sequence is a single component at it
            return np.ones(1), flat, np.full_like(flat, np.sqrt(self.reg_covar))
        gmm = GaussianMixture(min(self.components, len(flat)), covariance_type="diag", reg_covar=self.reg_covar,
                              random_state=self.seed).fit(flat)
        return gmm.weights_, gmm.means_, np.sqrt(gmm.covariances_)

    def sample(self, n: int, rng: np.random.Generator, bounds: ActionBounds, view: View | None = None,
               anchors: np.ndarray | None = None) -> Tensor:
        """``n`` valid sequences (n, L, 9) float32, in ``view``'s camera (needed when fitted in the base frame);
        the first ``len(anchors)`` are re-anchored on those base-frame grasp points (:func:`anchor`)."""
        if not hasattr(self, "groups"):
            raise PlanningError("TrajectoryGMM.sample before fit")
        if self.in_base and view is None:
            raise PlanningError("the GMM was fitted in the robot's base frame: give the current camera's view to sample")
        counts = np.array([g[0] for g in self.groups], dtype=np.float64)
        group = rng.choice(len(self.groups), size=n, p=counts / counts.sum())
        flat = np.zeros((n, self.length * A.DIM))
        for g, (_, weights, means, stds) in enumerate(self.groups):
            rows = np.flatnonzero(group == g)
            comp = rng.choice(len(weights), size=len(rows), p=weights / weights.sum())
            flat[rows] = means[comp] + stds[comp] * rng.standard_normal((len(rows), means.shape[1]))
        seqs = flat.reshape(n, self.length, A.DIM)
        seqs[..., A.MODE_COLUMN] = seqs[..., A.MODE_COLUMN].round()
        if anchors is not None and len(anchors):
            if not self.in_base:
                raise PlanningError("anchoring a GMM sample on a grasp point needs the base frame: fit with views")
            k = min(len(anchors), n)
            seqs[:k] = anchor(seqs[:k], np.asarray(anchors)[:k])
        if self.in_base:
            seqs = to_view(seqs, view, bounds.depth_range)
        return project(torch.from_numpy(seqs.astype(np.float32)), bounds)


@dataclass
class GMMProposals:
    """What :func:`gmm_proposals` returns: the sequences and how they were chosen."""

    seqs: Tensor  # (M, L, 9)
    ranked: Tensor  # (E,) trajectory indices, closest to the goal first
    distances: Tensor  # (E,) their goal distances
    top: Tensor  # indices of the trajectories the GMM was fitted to


def gmm_proposals(
    goal: Tensor,
    frame_features: Sequence[Tensor],
    trajectory_actions: Sequence[np.ndarray],
    n: int,
    length: int,
    bounds: ActionBounds,
    *,
    top: int = 10,
    components: int = 2,
    rank_by: str = "best",
    seed: int = 0,
    views: Sequence[View] | None = None,
    view: View | None = None,
    anchors: np.ndarray | None = None,
) -> GMMProposals:
    """Rank trajectories by goal distance (over the frames the first ``length`` actions reach), fit the GMM to
    the ``top`` best ones' actions, draw ``n`` sequences.

    ``frame_features[i]`` (T_i + 1, F) are trajectory i's frame features in the space of ``goal`` (F,),
    ``trajectory_actions[i]`` (T_i, 9) its actions, ``views[i]`` its camera (None: fit in pixel space);
    ``view`` is the current camera, ``anchors`` (A, 3) base-frame grasp points for the first A samples.
    """
    if len(frame_features) != len(trajectory_actions):
        raise PlanningError(f"{len(frame_features)} feature arrays for {len(trajectory_actions)} action arrays")
    ranked, dist = rank_trajectories(goal, frame_features, rank_by, horizon=length)
    chosen = ranked[: min(top, len(ranked))]
    seqs = np.stack([fit_length(trajectory_actions[int(i)], length) for i in chosen])
    fitted = TrajectoryGMM(components=components, seed=seed).fit(seqs, None if views is None else [views[int(i)] for i in chosen])
    out = fitted.sample(n, np.random.default_rng(seed), bounds, view, anchors) if n > 0 else torch.zeros(0, length, A.DIM)
    return GMMProposals(seqs=out, ranked=ranked, distances=dist, top=chosen)


def complete_with_cartesian(seqs: Tensor, length: int, generator: torch.Generator, std: float = A.DELTA_STD,
                            bounds: ActionBounds | None = None) -> Tensor:
    """Extend (N, k, 9) sequences (e.g. G's grasp + post-grasp actions) to (N, length, 9) with random
    Cartesian actions dy ~ N(0, std), as the robot data was collected; longer ones are cut."""
    n, k, _ = seqs.shape
    if k >= length:
        out = seqs[:, :length].clone()
    else:
        tail = torch.zeros(n, length - k, A.DIM, dtype=seqs.dtype, device=seqs.device)
        tail[..., A.MODE_COLUMN] = float(A.MODE_CARTESIAN)
        tail[..., A.DELTA] = std * torch.randn(n, length - k, 3, generator=generator, dtype=seqs.dtype, device=seqs.device)
        out = torch.cat([seqs, tail], dim=1)
    return project(out, bounds or ActionBounds())


def initial_proposals(goal: Tensor | None, frame_features: Sequence[Tensor], actions: Sequence[np.ndarray],
                      affordance_seqs: Tensor | None, config: PlanningConfig, bounds: ActionBounds, length: int,
                      seed: int, *, views: Sequence[View] | None = None, view: View | None = None,
                      anchors: np.ndarray | None = None) -> tuple[Tensor, GMMProposals | None]:
    """CEM's first population (M + N, length, 9): ``config.gmm_proposals`` sequences from the GMM fitted to the
    R_D trajectories nearest ``goal`` (F,) (frame features (T_i + 1, F), actions (T_i, 9) and, in the base frame,
    ``views`` per episode; ``view`` the current camera), the first ``config.num_anchored`` of them re-anchored
    on the base-frame grasp points ``anchors`` (A, 3); then the first ``config.affordance_proposals`` of G's
    ``affordance_seqs`` (n, length, 9)."""
    parts, gmm = [], None
    if config.gmm_proposals > 0:
        if config.gmm_frame == "base" and (views is None or view is None):
            raise PlanningError("planning.gmm_frame = base needs the camera of every R_D episode and the current one; "
                                "pass views and view, or set planning.gmm_frame=pixel")
        k = config.num_anchored
        if k and (anchors is None or len(anchors) < k):
            raise PlanningError(f"planning.anchor_fraction asks for {k} GMM proposals anchored on G's grasps but "
                                f"{0 if anchors is None else len(anchors)} grasp points were given")
        gmm = gmm_proposals(goal, frame_features, actions, config.gmm_proposals, length, bounds, top=config.top_trajectories,
                            components=config.gmm_components, rank_by=config.rank_by, seed=seed,
                            views=views if config.gmm_frame == "base" else None, view=view,
                            anchors=None if not k else np.asarray(anchors)[:k])
        parts.append(gmm.seqs)
    n = config.affordance_proposals
    if n > 0:
        got = 0 if affordance_seqs is None else affordance_seqs.shape[0]
        if got < n:
            raise PlanningError(f"config asks for {n} affordance-model proposals but {got} were given")
        parts.append(affordance_seqs[:n])
    return torch.cat(parts).float(), gmm
