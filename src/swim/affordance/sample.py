"""Proposals from G for a robot's RGB-D view: hybrid action sequences (eq. 1), what data collection and planning call.

A proposal is a grasp (mode 0: pixel from a mixture over G's keypoints plus noise, as VRB samples; depth
read from the depth image at that pixel, plus the robot's ``grasp_depth_offset`` behind the surface;
rotation from the robot's set) followed by ``waypoints`` post-grasp mode-0 actions (pixels along G's
trajectory for that grasp plus noise; depths on a path from the grasp depth that keeps moving towards the
camera, i.e. away from the surface, as the paper's appendix "Data Collection" says).
All N proposals share one encoder pass; the trajectory head runs on the K keypoints (or, with
``SampleConfig.trajectory_per_proposal``, on all N noisy grasps as one batch).
"""

from __future__ import annotations

import contextlib
from contextvars import ContextVar
from typing import Any, Callable, Iterator, NamedTuple, TypeVar

import numpy as np
import torch

from swim import actions
from swim.actions import RobotActionSpec
from swim.affordance.config import SampleConfig
from swim.affordance.data import prepare_image
from swim.affordance.model import AffordanceModel
from swim.errors import UserError
from swim.nn.precision import autocast

Box = tuple[float, float, float, float]


class Prediction(NamedTuple):
    """G's outputs for one image, in the full image's normalised coordinates. K keypoints, W waypoints."""

    keypoints: np.ndarray  # (K, 2) (u, v)
    weights: np.ndarray  # (K,) mixture weights (sum 1)
    trajectory: np.ndarray  # (W, 2) post-grasp waypoints from the best keypoint
    heatmap: np.ndarray  # (h, w) mixture heatmap over the (cropped) input, sums to 1


def _check_box(box: Box | None) -> Box:
    if box is None:
        return (0.0, 0.0, 1.0, 1.0)
    u0, v0, u1, v1 = (float(b) for b in box)
    if not (0.0 <= u0 < u1 <= 1.0 and 0.0 <= v0 < v1 <= 1.0):
        raise UserError(f"crop box {box}: expected normalised (u0, v0, u1, v1) with 0 <= u0 < u1 <= 1, 0 <= v0 < v1 <= 1")
    return (u0, v0, u1, v1)


def _pixel_box(rgb: np.ndarray, box: Box) -> tuple[int, int, int, int]:
    """The box snapped outwards to whole pixels: (x0, y0, x1, y1), at least one pixel wide."""
    H, W = rgb.shape[:2]
    x0, y0 = int(np.floor(box[0] * W)), int(np.floor(box[1] * H))
    return x0, y0, max(x0 + 1, int(np.ceil(box[2] * W))), max(y0 + 1, int(np.ceil(box[3] * H)))


def _snap(rgb: np.ndarray, box: Box | None) -> tuple[np.ndarray, Box]:
    """(the crop of ``rgb``, its normalised box) for a checked, pixel-snapped ``box``."""
    x0, y0, x1, y1 = _pixel_box(rgb, _check_box(box))
    H, W = rgb.shape[:2]
    return rgb[y0:y1, x0:x1], (x0 / W, y0 / H, x1 / W, y1 / H)


def _to_full(points: np.ndarray, box: Box) -> np.ndarray:
    return np.stack([box[0] + points[..., 0] * (box[2] - box[0]), box[1] + points[..., 1] * (box[3] - box[1])], -1)


def _check_rgb(rgb: np.ndarray) -> None:
    if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.shape[0] < 2 or rgb.shape[1] < 2:
        raise ValueError(f"rgb of shape {rgb.shape}: expected (H, W, 3) uint8")


def _check_proposal_inputs(rgb: np.ndarray, depth: np.ndarray, n: int) -> None:
    """What drawing ``n`` proposals on an RGB-D view needs: an (H, W, 3) image, depth registered to it, n >= 1."""
    _check_rgb(rgb)
    if depth.shape != rgb.shape[:2]:
        raise UserError(f"depth of shape {depth.shape} does not match rgb {rgb.shape[:2]}; register depth to the colour image")
    if n < 1:
        raise UserError(f"n = {n}: ask for at least one proposal")


#: G's passes on one view, kept while :func:`reused_passes` is open (one plan draws from the same view three times)
_PASSES: ContextVar[dict[Any, Any] | None] = ContextVar("g_passes", default=None)


@contextlib.contextmanager
def reused_passes() -> Iterator[None]:
    """Within this block, proposals on the same image and crop share G's encoder and keypoint-trajectory passes
    (the same numbers as recomputing them; G's weights must not change inside the block)."""
    token = _PASSES.set({})
    try:
        yield
    finally:
        _PASSES.reset(token)


T = TypeVar("T")


def _memo(key: tuple[Any, ...], compute: Callable[[], T]) -> T:
    """``compute()``, or inside :func:`reused_passes` the value it gave for ``key`` the first time."""
    store = _PASSES.get()
    if store is None:
        return compute()
    if key not in store:
        store[key] = compute()
    return store[key]


@torch.no_grad()
def _encode(model: AffordanceModel, crop: np.ndarray, precision: str):
    def compute():
        device = next(model.parameters()).device
        x = prepare_image(crop, model.config.image_size)[None].to(device)
        with autocast(precision, device):
            return model.encode(x)

    return _memo(("encode", id(model), crop.shape, crop.tobytes(), precision), compute)


@torch.no_grad()
def predict(model: AffordanceModel, rgb: np.ndarray, *, box: Box | None = None, precision: str = "auto") -> Prediction:
    """G on one (H, W, 3) image (optionally only the crop ``box``), mapped back to full-image coordinates."""
    _check_rgb(rgb)
    crop, box = _snap(rgb, box)
    model.eval()
    enc = _encode(model, crop, precision)
    best = model.best_keypoint(enc)
    with autocast(precision, best.device):
        traj = model.trajectory(enc.memory, best)
    mix = torch.logsumexp(enc.log_weights[:, :, None, None] + enc.log_heatmaps, dim=1)[0].exp()
    return Prediction(
        keypoints=_to_full(enc.keypoints[0].cpu().numpy(), box),
        weights=enc.log_weights[0].exp().cpu().numpy(),
        trajectory=_to_full(traj[0].float().cpu().numpy(), box),
        heatmap=mix.cpu().numpy(),
    )


def depth_at(depth: np.ndarray, pixels: np.ndarray, window: int) -> np.ndarray:
    """(N,) depth at normalised ``pixels`` (N, 2): the pixel's own reading when valid (finite, > 0), else the
    nearest valid reading within ``window`` pixels (a median over a window would put a grasp on the surface
    behind a thin handle or bar).

    Raises ValueError when a window holds no valid depth (a hole in the depth image).
    """
    H, W = depth.shape
    cols = np.clip(np.floor(pixels[:, 0] * W).astype(int), 0, W - 1)
    rows = np.clip(np.floor(pixels[:, 1] * H).astype(int), 0, H - 1)
    off = np.arange(-window, window + 1)
    rr = np.clip(rows[:, None, None] + off[None, :, None], 0, H - 1)
    cc = np.clip(cols[:, None, None] + off[None, None, :], 0, W - 1)
    patch = depth[rr, cc].reshape(len(pixels), -1).astype(np.float64)
    valid = np.isfinite(patch) & (patch > 0)
    bad = ~valid.any(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"depth image has no valid depth (finite, > 0) within {window} px of pixel (col {cols[i]}, row {rows[i]}); "
            "fill depth holes or raise SampleConfig.depth_window"
        )
    # distance of each window cell from the centre (Chebyshev, ties broken towards the row-major first)
    ring = np.maximum(np.abs(off)[:, None], np.abs(off)[None, :]).reshape(-1).astype(np.float64)
    nearest = np.argmin(np.where(valid, ring[None], np.inf), axis=1)
    return patch[np.arange(len(pixels)), nearest]


def proposal_depths(d_grasp: np.ndarray, m: int, rng: np.random.Generator, config: SampleConfig, spec: RobotActionSpec,
                    exact_first: bool = False) -> np.ndarray:
    """(n, 1 + m) depths of a grasp at ``d_grasp`` (n,) and its ``m`` post-grasp waypoints: a path that keeps
    moving towards the camera by |N(depth_bias, depth_std)| per waypoint, clipped to the robot's range.
    ``exact_first``: proposal 0 moves by exactly ``depth_bias`` per waypoint."""
    steps = np.abs(rng.normal(config.depth_bias, config.depth_std, (len(d_grasp), m)))
    if exact_first and m > 0:
        steps[0] = config.depth_bias
    path = np.concatenate([np.zeros((len(d_grasp), 1)), -np.cumsum(steps, axis=1)], axis=1)
    return np.clip(np.asarray(d_grasp, np.float64)[:, None] + path, *spec.depth_range)


def propose(
    model: AffordanceModel,
    rgb: np.ndarray,
    depth: np.ndarray,
    spec: RobotActionSpec,
    n: int,
    rng: np.random.Generator,
    *,
    config: SampleConfig = SampleConfig(),
    box: Box | None = None,
    greedy_first: bool = False,
    precision: str = "auto",
) -> np.ndarray:
    """N proposals (n, 1 + config.waypoints, 9) float32 of mode-0 hybrid actions for an RGB-D view.

    rgb (H, W, 3) uint8, depth (H, W) metres along the optical axis (0 / NaN = no reading), ``spec`` the
    robot (rotation axes, depth range). ``box`` (u0, v0, u1, v1) restricts proposals to a crop around an
    object (G sees only the crop). ``greedy_first``: proposal 0 is G's best keypoint and its trajectory,
    without noise and with rotation 0 (the "top proposal"). Every action passes ``actions.validate(.., spec)``.
    ``precision``: G's autocast (``auto`` resolved for the model's device, :mod:`swim.nn.precision`).
    """
    _check_proposal_inputs(rgb, depth, n)
    crop, box = _snap(rgb, box)
    model.eval()
    enc = _encode(model, crop, precision)
    weights = enc.log_weights[0].double().exp().cpu().numpy()
    keypoints = enc.keypoints[0].cpu().numpy()
    k = rng.choice(len(weights), size=n, p=weights / weights.sum())
    if greedy_first:
        k[0] = int(np.argmax(weights))
    grasp = keypoints[k] + rng.normal(0.0, config.pixel_noise, (n, 2))
    if greedy_first:
        grasp[0] = keypoints[k[0]]
    grasp = np.clip(grasp, 0.0, 1.0).astype(np.float32)
    if config.trajectory_per_proposal:
        traj = _trajectories(model, enc, grasp, precision)
    else:
        # keyed by the encoding's identity: inside reused_passes the store holds enc, so its id is not reused
        traj = _memo(("trajectory", id(enc)), lambda: _trajectories(model, enc, keypoints, precision))
        traj = traj[k] + (grasp - keypoints[k])[:, None]  # (n, W, 2) in crop coordinates
    W = traj.shape[1]
    m = config.waypoints
    picks = np.round(np.linspace(0, W - 1, m + 1)[1:]).astype(int) if m > 0 else np.zeros(0, int)
    way = traj[:, picks] + rng.normal(0.0, config.waypoint_noise, (n, m, 2))
    if greedy_first and m > 0:
        way[0] = traj[0, picks]
    pixels_c = np.concatenate([grasp[:, None], way], axis=1)  # (n, 1 + m, 2)
    return pixel_actions(pixels_c, box, depth, spec, rng, config, greedy_first=greedy_first)


@torch.no_grad()
def _trajectories(model: AffordanceModel, enc, queries: np.ndarray, precision: str) -> np.ndarray:
    """(Q, W, 2) G's post-grasp trajectories from the grasp points ``queries`` (Q, 2), in crop coordinates."""
    device = enc.memory.device
    with autocast(precision, device):
        index = torch.zeros(len(queries), dtype=torch.long, device=device)
        return model.trajectory(enc.memory, torch.from_numpy(queries).to(device), index).float().cpu().numpy()


def pixel_actions(pixels_c: np.ndarray, box: Box, depth: np.ndarray, spec: RobotActionSpec, rng: np.random.Generator,
                  config: SampleConfig, *, greedy_first: bool = False) -> np.ndarray:
    """Mode-0 sequences (n, 1 + m, 9) from a grasp and ``m`` waypoint pixels per proposal, ``pixels_c`` (n, 1 + m, 2)
    in the coordinates of the (snapped) crop ``box``: depth read at the grasp pixel plus the robot's offset, the
    waypoints' depths on :func:`proposal_depths`'s path, a rotation from the robot's set (0 for a greedy first)."""
    n, m = pixels_c.shape[0], pixels_c.shape[1] - 1
    # a pixel exactly on the right / bottom border would index past the image: keep it just inside
    pixels = np.clip(_to_full(np.clip(pixels_c, 0.0, 1.0), box), 0.0, np.nextafter(np.float32(1.0), np.float32(0.0)))
    d_grasp = depth_at(depth, pixels[:, 0], config.depth_window) + spec.grasp_depth_offset
    depths = proposal_depths(d_grasp, m, rng, config, spec, exact_first=greedy_first)
    rotation = actions.sample_rotation(rng, n, spec)
    if greedy_first:
        rotation[0] = 0.0
    out = actions.affordance(pixels.astype(np.float32), depths.astype(np.float32), np.repeat(rotation[:, None], 1 + m, axis=1))
    return actions.validate(out, spec, name="affordance proposal")


def crop_centre(rgb: np.ndarray, depth: np.ndarray, box: Box | None = None, config: SampleConfig = SampleConfig()) -> tuple[np.ndarray, float]:
    """The centre (2,) of the crop ``box`` (the image's without one), snapped as the samplers snap it, and the depth
    (m) read there as :func:`depth_at` reads a grasp's: where the paper's MBRL starts, near the detected object."""
    _check_proposal_inputs(rgb, depth, 1)
    _, box = _snap(rgb, box)
    centre = _to_full(np.full((1, 2), 0.5), box)
    return centre[0].astype(np.float32), float(depth_at(depth, centre, config.depth_window)[0])


def propose_in_crop(rgb: np.ndarray, depth: np.ndarray, spec: RobotActionSpec, n: int, rng: np.random.Generator, *,
                    config: SampleConfig = SampleConfig(), box: Box | None = None) -> np.ndarray:
    """N proposals (n, 1 + config.waypoints, 9) like :func:`propose`'s, without G: the grasp and every post-grasp
    pixel drawn uniformly in the crop ``box`` (the paper's MBRL-Pix and BC-Pix action space); depths and rotation
    as :func:`pixel_actions` makes them."""
    _check_proposal_inputs(rgb, depth, n)
    _, box = _snap(rgb, box)
    return pixel_actions(rng.random((n, 1 + config.waypoints, 2)), box, depth, spec, rng, config)
