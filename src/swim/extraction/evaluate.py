"""Extracted clips against ground truth (``DIR/truth/<narration_id>.json``, format in docs/humanvideo.md).

Errors are Euclidean distances in first-frame coordinates as fractions of the image width
(``hypot(du, dv * H / W)``). Per clip: the contact error is |p^g - grasp_point|; the trajectory error is
the mean over the clip's waypoints of |waypoint - hand_path at the waypoint's frame|; the post-grasp
waypoint error is that of the last waypoint (p^pg, the second action). Medians are over kept clips.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swim.data.clips import ClipDataset
from swim.data.npz import DataFormatError, read_json_object


def _err(a: np.ndarray, b: np.ndarray, aspect: float) -> float:
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return float(np.hypot(d[..., 0], d[..., 1] * aspect))


def load_truth(root: str | Path) -> dict[str, dict]:
    """``{narration_id: truth}`` of every ``root/truth/*.json``."""
    folder = Path(root) / "truth"
    files = sorted(folder.glob("*.json")) if folder.is_dir() else []
    if not files:
        raise DataFormatError(f"{folder}: no ground-truth files (<narration_id>.json); pass the folder `swim humanvideo generate` wrote")
    out = {}
    for f in files:
        t = read_json_object(f)
        for key in ("grasp", "hand_path", "image_size"):
            if key not in t:
                raise DataFormatError(f"{f}: ground truth lacks field {key!r}")
        out[str(t.get("narration_id", f.stem))] = t
    return out


def evaluate(clips_dir: str | Path, truth_dir: str | Path) -> dict:
    """Compare clips with truth; returns the figures (see the module docstring)."""
    truth = load_truth(truth_dir)
    data = ClipDataset(clips_dir)
    contact, traj, post, frame_err, false_contact, kept_true = [], [], [], [], 0, 0
    unknown = 0
    for clip in data:
        t = truth.get(clip.clip_id)
        if t is None:
            unknown += 1
            continue
        W, H = t["image_size"]
        aspect = H / W
        if not t["grasp"]:
            false_contact += 1
            continue
        kept_true += 1
        gp = t.get("grasp_point")
        if gp is None and t.get("contact_points"):
            gp = np.mean(np.asarray(t["contact_points"], np.float64), axis=0)
        if gp is not None:
            contact.append(_err(clip.action_pixels[0], gp, aspect))
        if t.get("contact_frame") is not None:
            frame_err.append(abs(int(clip.keyframe_index[1]) - int(t["contact_frame"])))
        path = {int(f): (u, v) for f, u, v in t["hand_path"]}
        frames = clip.meta.get("trajectory_frames", [])
        errs = [_err(p, path[f], aspect) for p, f in zip(clip.trajectory, frames) if f in path]
        if errs:
            traj.append(float(np.mean(errs)))
        if frames and frames[-1] in path:
            post.append(_err(clip.action_pixels[-1], path[frames[-1]], aspect))
    n_true = sum(1 for t in truth.values() if t["grasp"])
    kept = kept_true + false_contact
    med = lambda x: float(np.median(x)) if x else None  # noqa: E731
    return {
        "clips": len(truth),
        "clips_with_grasp": n_true,
        "kept": kept,
        "kept_fraction": kept / len(truth) if truth else 0.0,
        "kept_fraction_of_grasps": kept_true / n_true if n_true else None,
        "false_contact_fraction": false_contact / kept if kept else 0.0,
        "contact_error_median": med(contact),
        "contact_error_p90": float(np.percentile(contact, 90)) if contact else None,
        "trajectory_error_median": med(traj),
        "post_grasp_waypoint_error_median": med(post),
        "contact_frame_error_median": med(frame_err),
        "clips_without_truth": unknown,
    }
