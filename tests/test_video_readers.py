"""Readers on small files in the real formats: EPIC_100 CSVs, rgb_frames JPEG folders, mp4 files (PyAV)."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from swim.video.annotations import COLUMNS, AnnotationError, find_annotation_files, read_annotations
from swim.video.frames import FrameError, FrameFolder, MissingFrameError, frame_path
from swim.video.sampling import clip_window, parse_shard, shard_items
from swim.video.videofile import VideoFile

# two rows of the real EPIC_100_train.csv, as released
REAL_ROWS = [
    ["P01_01_0", "P01", "P01_01", "00:00:01.089", "00:00:00.14", "00:00:03.37", "8", "202", "open door", "open", "3",
     "door", "3", "['door']", "[3]"],
    ["P01_01_1", "P01", "P01_01", "00:00:02.629", "00:00:04.37", "00:00:06.17", "262", "370", "turn on light", "turn-on",
     "6", "light", "114", "['light']", "[114]"],
]


def _write_csv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def test_real_csv(tmp_path: Path) -> None:
    path = _write_csv(tmp_path / "EPIC_100_train.csv", list(COLUMNS), REAL_ROWS)
    acts = read_annotations(path)
    assert [a.narration_id for a in acts] == ["P01_01_0", "P01_01_1"]
    a = acts[0]
    assert (a.video_id, a.start_frame, a.stop_frame, a.verb, a.noun, a.noun_class) == ("P01_01", 8, 202, "open", "door", 3)
    assert a.num_frames == 195
    assert find_annotation_files(tmp_path) == [path]


@pytest.mark.parametrize("column", ["start_frame", "video_id", "narration_id"])
def test_csv_without_a_required_column(tmp_path: Path, column: str) -> None:
    k = COLUMNS.index(column)
    header = [c for c in COLUMNS if c != column]
    rows = [r[:k] + r[k + 1 :] for r in REAL_ROWS]
    path = _write_csv(tmp_path / "EPIC_100_train.csv", header, rows)
    with pytest.raises(AnnotationError, match=f"{path}.*column '{column}'"):
        read_annotations(path)


def test_csv_bad_values(tmp_path: Path) -> None:
    rows = [list(REAL_ROWS[0])]
    rows[0][6] = "eight"
    path = _write_csv(tmp_path / "a.csv", list(COLUMNS), rows)
    with pytest.raises(AnnotationError, match=r"row 2 column 'start_frame' = 'eight'"):
        read_annotations(path)
    rows[0][6], rows[0][7] = "50", "10"
    _write_csv(path, list(COLUMNS), rows)
    with pytest.raises(AnnotationError, match="start_frame 50 / stop_frame 10"):
        read_annotations(path)


def test_empty_folder_has_no_annotations(tmp_path: Path) -> None:
    with pytest.raises(AnnotationError, match="no annotations CSV"):
        find_annotation_files(tmp_path)


def _frames_folder(root: Path, n: int = 5) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    imgs = []
    for f in range(1, n + 1):
        img = cv2.GaussianBlur((rng.random((256, 456, 3)) * 255).astype(np.uint8), (7, 7), 0)
        p = frame_path(root, "P01_01", f)
        p.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        imgs.append(img)
    return imgs


def test_frame_folder(tmp_path: Path) -> None:
    truth = _frames_folder(tmp_path)
    assert frame_path(tmp_path, "P01_01", 3) == tmp_path / "P01" / "rgb_frames" / "P01_01" / "frame_0000000003.jpg"
    folder = FrameFolder(tmp_path, "P01_01")
    got = folder.read_range(2, 4)
    assert len(got) == 3 and got[0].shape == (256, 456, 3) and got[0].dtype == np.uint8
    assert np.abs(got[0].astype(int) - truth[1]).mean() < 4  # RGB order, the right frame
    assert np.abs(got[0].astype(int) - truth[2]).mean() > 10
    with pytest.raises(MissingFrameError, match="frame_0000000006.jpg: missing frame"):
        folder.read_range(4, 9)


def test_corrupt_and_truncated_jpeg(tmp_path: Path) -> None:
    _frames_folder(tmp_path, 3)
    folder = FrameFolder(tmp_path, "P01_01")
    p2, p3 = folder.path(2), folder.path(3)
    data = p2.read_bytes()
    p2.write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameError, match=r"frame_0000000002.jpg: truncated JPEG"):
        folder.read(2)
    p3.write_bytes(b"\xff\xd8" + bytes(200) + b"\xff\xd9")
    with pytest.raises(FrameError, match=r"frame_0000000003.jpg: corrupt JPEG"):
        folder.read(3)
    p3.write_bytes(b"PNG not a jpeg")
    with pytest.raises(FrameError, match="not a JPEG"):
        folder.read(3)


def _write_mp4(path: Path, n: int, size: tuple[int, int] = (160, 96), fps: int = 25) -> None:
    import av

    with av.open(str(path), "w") as c:
        s = c.add_stream("mpeg4", rate=fps)
        s.width, s.height, s.pix_fmt = size[0], size[1], "yuv420p"
        s.options = {"g": "8"}  # key frame every 8 frames: seeking is exercised
        for i in range(n):
            img = np.full((size[1], size[0], 3), 10 + 8 * i, np.uint8)
            img[:, : 4 + 4 * i, 0] = 255  # a red bar whose width encodes the frame index
            for pkt in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)


def test_mp4_through_pyav(tmp_path: Path) -> None:
    path = tmp_path / "P02_03.mp4"
    _write_mp4(path, 24)
    v = VideoFile(path)
    assert v.video_id == "P02_03" and (v.width, v.height) == (160, 96) and float(v.fps) == 25.0
    for start, stop in ((1, 3), (10, 14), (20, 24)):
        got = v.read_range(start, stop)
        assert len(got) == stop - start + 1
        for f, img in zip(range(start, stop + 1), got):
            assert abs(float(img[48, 100, 1]) - (10 + 8 * (f - 1))) < 6, f  # the brightness says which frame
    many = v.read_many([12, 5])
    assert sorted(many) == [5, 12]
    with pytest.raises(MissingFrameError, match="frame 25 missing"):
        v.read_range(23, 25)
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(path.read_bytes()[:300])
    with pytest.raises(FrameError, match="bad.mp4"):
        VideoFile(bad).read_range(1, 5)


def test_sampling_and_shards() -> None:
    from swim.video.annotations import EpicAction

    a = EpicAction("P01_01_0", "P01", "P01_01", 10, 200)
    assert clip_window(a).frames == range(10, 201)
    assert clip_window(a, max_frames=50).frames == range(10, 60)
    assert parse_shard("1/3") == (1, 3)
    for bad in ("3/3", "x", "1/0"):
        with pytest.raises(ValueError, match="--shard"):
            parse_shard(bad)
    items = list(range(10))
    parts = [shard_items(items, i, 3) for i in range(3)]
    assert sorted(sum(parts, [])) == items and all(set(p).isdisjoint(q) for p in parts for q in parts if p is not q)


def test_mediapipe_missing_says_what_to_install() -> None:
    from swim.extraction import mediapipe_backend as mb

    try:
        import mediapipe  # noqa: F401
    except ImportError:
        with pytest.raises(mb.MediaPipeUnavailable, match=r"mediapipe==0\.10\.21"):
            mb.MediaPipeHands()
    else:
        pytest.skip("mediapipe installed: the missing-package error cannot be shown")
