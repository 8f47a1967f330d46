"""A picture for a person to check a generated clip: frames with the detection boxes and the true contact drawn."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from swim.data.npz import DataFormatError
from swim.errors import library_errors
from swim.video.detections import HandSide, HandState, detections_path, read_video_detections
from swim.humanvideo import epic

_STATE = {HandState.NO_CONTACT: "N", HandState.SELF_CONTACT: "S", HandState.ANOTHER_PERSON: "O",
          HandState.PORTABLE_OBJECT: "P", HandState.STATIONARY_OBJECT: "F"}


def draw_frame(img: np.ndarray, det, points: list | None = None, path: list | None = None) -> np.ndarray:
    """(H, W, 3) RGB with hand boxes (blue, labelled side/state), object boxes (yellow), points and a path (green)."""
    out = img.copy()
    h, w = out.shape[:2]

    def px(b):
        return (int(b.left * w), int(b.top * h)), (int(b.right * w) - 1, int(b.bottom * h) - 1)

    for o in det.objects:
        cv2.rectangle(out, *px(o.bbox), (255, 220, 0), 1)
    for hd in det.hands:
        p0, p1 = px(hd.bbox)
        cv2.rectangle(out, p0, p1, (0, 120, 255), 1)
        label = ("R" if hd.side == HandSide.RIGHT else "L") + _STATE[hd.state]
        cv2.putText(out, label, (p0[0], max(8, p0[1] - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (0, 120, 255), 1, cv2.LINE_AA)
    if path:
        pts = np.array([[u * w, v * h] for u, v in path], np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, (0, 255, 0), 1, cv2.LINE_AA)
    for u, v in points or []:
        cv2.circle(out, (int(u * w), int(v * h)), 2, (0, 255, 0), -1)
    return out


def montage(root: str | Path, narration_id: str, out_png: str | Path, n: int = 6, scale: float = 0.5) -> Path:
    """Write a PNG of ``n`` frames of one annotated segment of a generated set.

    The first tile shows the true contact points and hand path in first-frame coordinates; the contact frame's
    tile shows the contact points as seen in that frame.
    """
    root = Path(root)
    truth_file = root / "truth" / f"{narration_id}.json"
    if not truth_file.is_file():
        raise DataFormatError(f"{truth_file}: no ground truth for --narration-id {narration_id}; see {root / 'truth'}")
    with library_errors(DataFormatError, truth_file, "regenerate the set with `swim humanvideo generate`"):
        truth = json.loads(truth_file.read_text())
        vid = truth["video_id"]
        frames = set(np.linspace(truth["start_frame"], truth["stop_frame"], n).round().astype(int).tolist())
        contact = truth["contact_frame"]
    dets = read_video_detections(detections_path(root / "hand-objects", vid), vid)
    if contact is not None and contact not in frames:
        frames.discard(min(frames, key=lambda f: abs(f - contact) if f != truth["start_frame"] else 1 << 30))
        frames.add(contact)
    tiles = []
    for f in sorted(frames):
        img = cv2.imread(str(epic.frames_dir(root, vid) / epic.frame_name(int(f))))[..., ::-1]
        if f == truth["start_frame"]:
            tile = draw_frame(img, dets[f], truth["contact_points"], [p[1:] for p in truth["hand_path"]])
        elif f == contact:
            tile = draw_frame(img, dets[f], truth.get("contact_points_at_contact_frame"))
        else:
            tile = draw_frame(img, dets[f])
        cv2.putText(tile, f"{f}", (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    cols = 3
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.concatenate([np.concatenate(tiles[i:i + cols], 1) for i in range(0, len(tiles), cols)], 0)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out_png), grid[..., ::-1])
    return out_png
