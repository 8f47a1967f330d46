"""Extraction on toy planar clips with exact truth, bad inputs, resume, shards, and the CLI end to end."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from swim.cli.main import main
from swim.data.clips import ClipDataset, clip_paths
from swim.data.npz import DataFormatError
from swim.extraction import pipeline
from swim.video.detections import detections_path, read_video_detections, write_video_detections
from swim.extraction.evaluate import evaluate
from swim.extraction.extract import ExtractionConfig, Rejected, extract_clip
from swim.video.annotations import AnnotationError, read_annotations
from swim.video.frames import FrameFolder, frame_path
from swim.synthetic.epic import ToySegment, write_toy_epic

SEGMENTS = [
    ToySegment(frames=40, contact_at=14),
    ToySegment(frames=40, contact_at=16, camera_motion=1.5),
    ToySegment(frames=40, contact_at=14, grasp=False, false_contact_rate=0.15),
    ToySegment(frames=40, contact_at=12),
]


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("toy")
    write_toy_epic(root, SEGMENTS, seed=3)
    return root


def _copy(toy: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "epic"
    shutil.copytree(toy, dst)
    return dst


def test_extracts_known_truth(toy: Path, tmp_path: Path) -> None:
    out = tmp_path / "clips"
    s = pipeline.run_extraction(toy, out, ExtractionConfig.preset("debug"))
    assert s["clips"] == 4 and s["kept"] == 3 and s["rejected"] == {"no_contact": 1}
    m = evaluate(out, toy)
    assert m["kept_fraction_of_grasps"] == 1.0 and m["false_contact_fraction"] == 0.0
    assert m["contact_error_median"] < 0.015, m
    assert m["trajectory_error_median"] < 0.02, m
    assert m["post_grasp_waypoint_error_median"] < 0.03, m
    assert m["contact_frame_error_median"] <= 1
    clip = ClipDataset(out)[0]
    assert clip.frames.shape == (3, 64, 64, 3) and clip.action_pixels.shape == (2, 2)
    assert np.array_equal(clip.action_pixels[1], clip.trajectory[-1])
    start, t1, t2 = clip.keyframe_index
    assert start == clip.meta["start_frame"] < t1 == clip.meta["contact_frame"] < t2 == clip.meta["trajectory_frames"][-1]
    summary = json.loads((out / "extract_summary.shard-00000.json").read_text())
    assert summary["kept"] == 3


def test_compensation_matters_under_camera_motion(toy: Path, tmp_path: Path) -> None:
    pipeline.run_extraction(toy, tmp_path / "off", ExtractionConfig(image_size=32, compensate_camera=False))
    on = tmp_path / "on"
    pipeline.run_extraction(toy, on, ExtractionConfig(image_size=32))
    m_off, m_on = evaluate(tmp_path / "off", toy), evaluate(on, toy)
    assert m_off["contact_error_median"] > 2 * m_on["contact_error_median"], (m_off, m_on)


def test_homography_chain_matches_truth(toy: Path) -> None:
    from swim.extraction.extract import _chain_homographies
    from swim.extraction.homography import apply

    acts = read_annotations(toy / "EPIC_100_train.csv")
    dets = read_video_detections(detections_path(toy / "hand-objects", "P01_01"))
    a = acts[1]
    truth = json.loads((toy / "truth" / f"{a.narration_id}.json").read_text())
    chain = list(range(a.start_frame, a.stop_frame + 1, 4))
    imgs = FrameFolder(toy, "P01_01").read_many(chain)
    Hs = _chain_homographies(a, FrameFolder(toy, "P01_01"), chain, imgs, dets, ExtractionConfig())
    pts = np.array([[60.0, 40.0], [228.0, 128.0], [400.0, 220.0]])
    worst = max(np.abs(apply(Hs[f], pts) - apply(np.array(truth["true_to_first"][str(f)]), pts)).max() for f in chain)
    assert worst < 4.0  # pixels, after up to 40 frames of pan, roll and zoom


def test_rejects_clip_when_view_is_textureless(toy: Path) -> None:
    acts = read_annotations(toy / "EPIC_100_train.csv")
    dets = read_video_detections(detections_path(toy / "hand-objects", "P01_01"))

    class Flat:
        video_id = "P01_01"

        def read_many(self, frames):
            return {f: np.full((256, 456, 3), 90, np.uint8) for f in frames}

    with pytest.raises(Rejected) as e:
        extract_clip(acts[0], Flat(), dets, ExtractionConfig())
    assert e.value.reason == "homography_failed"
    with pytest.raises(Rejected) as e:  # no camera model needed, but there is no skin either
        extract_clip(acts[0], Flat(), dets, ExtractionConfig(compensate_camera=False))
    assert e.value.reason == "no_skin"


def _only_clip_files(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "shard-00000").iterdir())


def test_corrupt_and_missing_frames_skip_the_clip(toy: Path, tmp_path: Path) -> None:
    epic = _copy(toy, tmp_path)
    acts = read_annotations(epic / "EPIC_100_train.csv")
    p = frame_path(epic, "P01_01", acts[0].start_frame)
    p.write_bytes(p.read_bytes()[:500])  # truncated JPEG
    frame_path(epic, "P01_01", acts[1].start_frame).unlink()  # missing frame
    out = tmp_path / "clips"
    s = pipeline.run_extraction(epic, out, ExtractionConfig(image_size=32))
    assert s["rejected"] == {"corrupt_frame": 1, "missing_frame": 1, "no_contact": 1} and s["kept"] == 1
    assert any("truncated JPEG" in e and str(p) in e for e in s["errors"])
    assert any("missing frame" in e for e in s["errors"])
    assert _only_clip_files(out) == [f"{acts[3].narration_id}.npz"]  # nothing partial


def test_detections_of_another_video_and_malformed_pickles(toy: Path, tmp_path: Path) -> None:
    epic = _copy(toy, tmp_path)
    det = detections_path(epic / "hand-objects", "P01_01")
    frames = list(read_video_detections(det).values())
    for f in frames:
        f.video_id = "P01_02"
    write_video_detections(det, "P01_02", frames)
    s = pipeline.run_extraction(epic, tmp_path / "a", ExtractionConfig(image_size=32))
    assert s["rejected"] == {"bad_detections": 4} and s["kept"] == 0
    assert "video_id" in s["errors"][0] and "P01_01.pkl" in s["errors"][0]
    det.write_bytes(pickle.dumps([b"\x0a\xff\xff"]))
    s = pipeline.run_extraction(epic, tmp_path / "b", ExtractionConfig(image_size=32))
    assert s["rejected"] == {"bad_detections": 4}
    det.write_bytes(b"not a pickle at all")
    s = pipeline.run_extraction(epic, tmp_path / "c", ExtractionConfig(image_size=32))
    assert s["rejected"] == {"bad_detections": 4} and "malformed" in s["errors"][0]
    det.unlink()
    s = pipeline.run_extraction(epic, tmp_path / "d", ExtractionConfig(image_size=32))
    assert s["rejected"] == {"missing_detections": 4}
    assert _only_clip_files(tmp_path / "d") == []


def test_bad_csv_and_empty_folder(toy: Path, tmp_path: Path) -> None:
    epic = _copy(toy, tmp_path)
    csv_path = epic / "EPIC_100_train.csv"
    lines = csv_path.read_text().splitlines()
    csv_path.write_text("\n".join(l.replace("stop_frame", "end_frame", 1) for l in lines) + "\n")
    with pytest.raises(AnnotationError, match="lacks required column 'stop_frame'"):
        pipeline.run_extraction(epic, tmp_path / "x", ExtractionConfig())
    assert not (tmp_path / "x").exists()
    (tmp_path / "empty").mkdir()
    with pytest.raises(AnnotationError, match="no annotations CSV"):
        pipeline.run_extraction(tmp_path / "empty", tmp_path / "y", ExtractionConfig())


def test_resume_after_interruption(toy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "clips"
    cfg = ExtractionConfig(image_size=32)
    real = pipeline.extract_clip
    calls = []

    def interrupted(action, *a, **k):
        calls.append(action.narration_id)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(action, *a, **k)

    monkeypatch.setattr(pipeline, "extract_clip", interrupted)
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_extraction(toy, out, cfg)
    assert len(clip_paths(out)) == 1
    first = clip_paths(out)[0].read_bytes()
    calls.clear()
    monkeypatch.setattr(pipeline, "extract_clip", real)
    s = pipeline.run_extraction(toy, out, cfg)
    assert s["existing"] == 1 and s["written"] == 2 and s["kept"] == 3
    assert clip_paths(out)[0].read_bytes() == first  # kept, not rewritten
    with pytest.raises(DataFormatError, match="other settings.*image_size"):
        pipeline.run_extraction(toy, out, ExtractionConfig(image_size=48))


def test_shards_partition_and_workers(toy: Path, tmp_path: Path) -> None:
    out = tmp_path / "clips"
    cfg = ExtractionConfig(image_size=32)
    a = pipeline.run_extraction(toy, out, cfg, shard=(0, 2))
    b = pipeline.run_extraction(toy, out, cfg, shard=(1, 2), workers=2)
    assert a["clips"] + b["clips"] == 4 and a["kept"] + b["kept"] == 3
    names = [p.parent.name for p in clip_paths(out)]
    assert set(names) <= {"shard-00000", "shard-00001"}
    single = tmp_path / "single"
    pipeline.run_extraction(toy, single, cfg)
    by_id = {c.clip_id: c for c in ClipDataset(single)}
    for c in ClipDataset(out):  # same seed, same result, whichever shard and process
        assert np.array_equal(c.action_pixels, by_id[c.clip_id].action_pixels)
        assert np.array_equal(c.frames, by_id[c.clip_id].frames)


def test_cli_end_to_end(toy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "clips"
    assert main(["extract", "--epic", str(toy), "--out", str(out), "--preset", "debug", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["kept"] == 3
    assert main(["extract", "evaluate", "--clips", str(out), "--truth", str(toy), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    for key in ("clips", "kept_fraction", "contact_error_median", "trajectory_error_median", "false_contact_fraction"):
        assert key in m
    assert m["clips"] == 4 and m["kept_fraction"] == 0.75
    png = tmp_path / "overlay.png"
    assert main(["extract", "overlay", "--clips", str(out), "--out", str(png)]) == 0
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] == 128 and img.shape[1] == 3 * 128
    assert main(["extract", "--epic", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_video_file_with_detections_beside_it(toy: Path, tmp_path: Path) -> None:
    import av

    epic = _copy(toy, tmp_path)
    folder = FrameFolder(epic, "P01_01")
    n = len(list(folder.dir.glob("frame_*.jpg")))
    video = epic / "P01" / "videos" / "P01_01.MP4"
    video.parent.mkdir(parents=True)
    with av.open(str(video), "w") as c:
        s = c.add_stream("mpeg4", rate=30)
        s.width, s.height, s.pix_fmt = 456, 256, "yuv420p"
        s.bit_rate = 8_000_000
        for f in range(1, n + 1):
            for pkt in s.encode(av.VideoFrame.from_ndarray(folder.read(f), format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    shutil.rmtree(epic / "P01" / "rgb_frames")
    shutil.move(str(detections_path(epic / "hand-objects", "P01_01")), str(video.with_suffix(".pkl")))
    out = tmp_path / "clips"
    s = pipeline.run_extraction(epic, out, ExtractionConfig(image_size=32))
    assert s["kept"] == 3, s
    m = evaluate(out, toy)
    assert m["contact_error_median"] < 0.02 and m["trajectory_error_median"] < 0.03, m
