"""The synthetic human-video set: EPIC layout, determinism, resume, truth against detections."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from swim.camera import Extrinsics, Intrinsics, project
from swim.atomic import HOST, is_temporary
from swim.video.detections import HandState, detections_path, read_video_detections
from swim.humanvideo import epic
from swim.humanvideo.config import HumanVideoConfig, NoiseConfig
from swim.humanvideo.generate import MARKERS, GenerationError, generate

EPIC_COLUMNS = [
    "narration_id", "participant_id", "video_id", "narration_timestamp", "start_timestamp", "stop_timestamp",
    "start_frame", "stop_frame", "narration", "verb", "verb_class", "noun", "noun_class", "all_nouns", "all_noun_classes",
]
CLIPS, SEED = 3, 7


def _cfg(noise: NoiseConfig | None = None) -> HumanVideoConfig:
    # clip 2 of 3 is a reach without touch; two videos (2 + 1 clips) of one participant
    cfg = HumanVideoConfig.preset("debug").with_overrides({"no_grasp_fraction": "0.34", "width": "128", "height": "72"})
    return cfg if noise is None else dataclasses.replace(cfg, noise=noise)


@pytest.fixture(scope="module")
def clean_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("hv") / "clean"
    generate(out, CLIPS, SEED, _cfg(NoiseConfig.clean()))
    return out


@pytest.fixture(scope="module")
def noisy_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("hv") / "noisy"
    generate(out, CLIPS, SEED, _cfg())
    return out


def _rows(root: Path) -> list[dict[str, str]]:
    with open(root / "EPIC_100_train.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_layout_and_csv_are_epic(noisy_set: Path) -> None:
    root = noisy_set
    header = (root / "EPIC_100_train.csv").read_text().splitlines()[0].split(",")
    assert header == EPIC_COLUMNS
    rows = _rows(root)
    assert [r["narration_id"] for r in rows] == ["P01_01_0", "P01_01_1", "P01_02_0"]
    ts = re.compile(r"^\d\d:\d\d:\d\d\.\d\d$")
    for r in rows:
        assert r["participant_id"] == "P01" and r["video_id"] == r["narration_id"].rsplit("_", 1)[0]
        assert all(ts.match(r[k]) for k in ("narration_timestamp", "start_timestamp", "stop_timestamp"))
        assert r["all_nouns"] == f"['{r['noun']}']" and r["all_noun_classes"] == f"[{r['noun_class']}]"
        assert r["narration"] == f"{r['verb']} {r['noun']}"
        start, stop = int(r["start_frame"]), int(r["stop_frame"])
        assert 1 <= start < stop
        seconds = (stop - start) / 8.0
        assert 2.0 <= seconds <= 4.0  # segments of about 3 s
        folder = root / "P01" / "rgb_frames" / r["video_id"]
        assert (folder / f"frame_{stop:010d}.jpg").exists()
    for vid in ("P01_01", "P01_02"):
        names = sorted(p.name for p in (root / "P01" / "rgb_frames" / vid).iterdir())
        assert names == [epic.frame_name(i) for i in range(1, len(names) + 1)]
        img = cv2.imread(str(root / "P01" / "rgb_frames" / vid / names[0]))
        assert img.shape == (72, 128, 3)
        dets = read_video_detections(detections_path(root / "hand-objects", vid), vid)
        assert sorted(dets) == list(range(1, len(names) + 1))
    assert not [p for p in root.rglob("*") if is_temporary(p.name)]


def test_same_seed_same_bytes_and_resume(noisy_set: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    generate(again, CLIPS, SEED, _cfg(), workers=2)  # two processes render what one did (as swim run renders it)
    files = sorted(p.relative_to(noisy_set) for p in noisy_set.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (noisy_set / f).read_bytes() == (again / f).read_bytes(), f
    # an interrupted video (no marker, a half-written folder) is redone, identically; finished ones are kept
    (again / MARKERS / "P01_02.json").unlink()
    frames = again / "P01" / "rgb_frames" / "P01_02"
    shutil.rmtree(frames)
    (frames.parent / ".P01_02.partial").mkdir()  # as a swim before tagged temporaries left it
    (frames.parent / ".P01_02.partial" / "frame_0000000001.jpg").write_bytes(b"junk")
    killed = frames.parent / f".P01_02.swimtmp~{HOST}~{2**22 + 1}~0badf00d"  # a writer killed with SIGKILL
    killed.mkdir()
    kept = (again / "P01" / "rgb_frames" / "P01_01" / "frame_0000000001.jpg").stat().st_mtime_ns
    summary = generate(again, CLIPS, SEED, _cfg())
    assert summary["rendered_videos"] == 1
    assert (again / "P01" / "rgb_frames" / "P01_01" / "frame_0000000001.jpg").stat().st_mtime_ns == kept
    for f in files:
        assert (noisy_set / f).read_bytes() == (again / f).read_bytes(), f
    assert not (frames.parent / ".P01_02.partial").exists() and not killed.exists()
    with pytest.raises(GenerationError, match="seed"):
        generate(again, CLIPS, SEED + 1, _cfg())


def test_other_seed_other_frames(noisy_set: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    generate(other, 1, SEED + 1, _cfg())
    a = (noisy_set / "P01" / "rgb_frames" / "P01_01" / "frame_0000000001.jpg").read_bytes()
    b = (other / "P01" / "rgb_frames" / "P01_01" / "frame_0000000001.jpg").read_bytes()
    assert a != b


def _px_inside(uv, box, w: int, h: int, tol_px: float = 2.0) -> bool:
    u, v = uv
    return (box.left * w - tol_px <= u * w <= box.right * w + tol_px) and (box.top * h - tol_px <= v * h <= box.bottom * h + tol_px)


def test_truth_agrees_with_clean_detections(clean_set: Path) -> None:
    root = clean_set
    truths = [json.loads(p.read_text()) for p in sorted((root / "truth").glob("*.json"))]
    assert len(truths) == CLIPS
    by_id = {t["narration_id"]: t for t in truths}
    grasped = [t for t in truths if t["grasp"]]
    assert [t["narration_id"] for t in truths if not t["grasp"]] == ["P01_02_0"]
    assert len(grasped) == 2
    for t in truths:
        w, h = t["image_size"]
        assert (w, h) == (128, 72)
        dets = read_video_detections(detections_path(root / "hand-objects", t["video_id"]), t["video_id"])
        segment = range(t["start_frame"], t["stop_frame"] + 1)
        reported = [f for f in segment if any(hd.state.is_object_contact for hd in dets[f].hands)]
        if not t["grasp"]:
            assert t["contact_frame"] is None and t["contact_points"] == [] and t["hand_path"] == []
            assert reported == []  # clean detections: no contact where none happened
            continue
        c = t["contact_frame"]
        assert t["start_frame"] < c <= t["stop_frame"]
        assert reported and reported[0] == c  # the clean detector sees the contact from the true contact frame on
        stationary = t["kind"] != "free"
        want = HandState.STATIONARY_OBJECT if stationary else HandState.PORTABLE_OBJECT
        assert all(hd.state == want for f in reported for hd in dets[f].hands)
        assert [p[0] for p in t["hand_path"]] == list(range(c, t["stop_frame"] + 1))
        assert len(t["contact_points"]) >= 1
        assert np.allclose(t["grasp_point"], np.mean(t["contact_points"], axis=0))
        # the 3-D points, camera and intrinsics of the truth reproduce its first-frame pixels
        intr = Intrinsics.from_array(np.asarray(t["intrinsics"]))
        uv, depth = project(np.asarray(t["contact_points_world"]), intr, Extrinsics(np.asarray(t["camera_start"])))
        assert np.allclose(uv, t["contact_points"]) and np.all(depth > 0.2)
        # the true contact points lie on the object and the hand in the contact frame
        objects = dets[c].objects
        assert len(objects) == 1
        hand = dets[c].hands[0].bbox
        # the hand box is of the first touching frame, the points of the closed grasp a few frames on (the fingers
        # curl further): allow two segmentation pixels (boxes come from the half-resolution segmentation)
        for uv in t["contact_points_at_contact_frame"]:
            assert _px_inside(uv, objects[0].bbox, w, h), (uv, objects[0].bbox)
            assert _px_inside(uv, hand, w, h, tol_px=5.0), (uv, hand)
        # the hand path starts at the grasp point, and the object is really moved: the hand travels
        path = np.asarray(t["hand_path"])[:, 1:]
        assert np.linalg.norm(path[-1] - path[0]) > 0.02
        assert by_id[t["narration_id"]]["object"] in epic.NOUN_CLASSES


def test_noise_changes_detections_not_frames_or_truth(clean_set: Path, noisy_set: Path) -> None:
    frame = Path("P01") / "rgb_frames" / "P01_01" / "frame_0000000010.jpg"
    assert (clean_set / frame).read_bytes() == (noisy_set / frame).read_bytes()
    for t in (clean_set / "truth").glob("*.json"):
        assert t.read_bytes() == (noisy_set / "truth" / t.name).read_bytes()
    clean = read_video_detections(detections_path(clean_set / "hand-objects", "P01_01"), "P01_01")
    noisy = read_video_detections(detections_path(noisy_set / "hand-objects", "P01_01"), "P01_01")
    moved = sum(1 for f in clean if clean[f].hands and noisy[f].hands and clean[f].hands[0].bbox != noisy[f].hands[0].bbox)
    assert moved > 0.5 * sum(1 for f in clean if clean[f].hands)
