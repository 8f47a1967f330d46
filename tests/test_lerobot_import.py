"""LeRobot import (v2.1 with embedded images or mp4, v3.0 with concatenated mp4) on small datasets written here."""

from __future__ import annotations

import io
import json
import math
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from swim.cli.main import main
from swim.data.episodes import EpisodeDataset
from swim.data.lerobot import LeRobotImportConfig, import_lerobot
from swim.data.npz import DataFormatError

FPS = 10
SIZE = 16
LENGTHS = (6, 8)  # frames per episode
KEY = "observation.images.image"


def frame(e: int, i: int) -> np.ndarray:
    """A flat colour per (episode, frame), so lossy video keeps it within a few levels."""
    return np.full((SIZE, SIZE, 3), (30 + 90 * e, 40 + 20 * i, 200 - 15 * i), dtype=np.uint8)


def structured(e: int, i: int) -> list[float]:
    """8-d [mode, roll, u, v, depth, dx, dy, dz]: three affordance steps, then Cartesian ones."""
    if i < 3:
        return [0.0, -math.pi / 4 + 0.01 * (i == 1), 0.1 * (i + 1), 0.5 + 0.05 * e, 0.6 + 0.1 * i, 0.0, 0.0, 0.0]
    return [1.0, 0.0, 0.0, 0.0, 0.0, 0.01 * i, -0.02, 0.03 * e]


def rows(e: int, start_index: int, embed: bool) -> dict[str, list]:
    n = LENGTHS[e]
    out = {
        "structured_action": [structured(e, i) for i in range(n)],
        "action": [[0.0] * 8 for _ in range(n)],
        "timestamp": [i / FPS for i in range(n)],
        "frame_index": list(range(n)),
        "episode_index": [e] * n,
        "index": list(range(start_index, start_index + n)),
        "task_index": [e] * n,
    }
    if embed:
        out[KEY] = [{"bytes": png(frame(e, i)), "path": f"frame_{e}_{i}.png"} for i in range(n)]
    return out


def png(img: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def write_table(path: Path, data: dict[str, list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: pa.array(v, type=pa.list_(pa.float32())) if k in ("structured_action", "action") else pa.array(v)
              for k, v in data.items()}
    pq.write_table(pa.table(arrays), path)


def write_mp4(path: Path, frames: list[np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=FPS, options={"crf": "0"})
        stream.width = stream.height = SIZE
        stream.pix_fmt = "yuv420p"
        stream.time_base = Fraction(1, FPS)
        for i, img in enumerate(frames):
            f = av.VideoFrame.from_ndarray(img, format="rgb24")
            f.pts = i
            out.mux(stream.encode(f))
        out.mux(stream.encode())


def features(video: bool) -> dict:
    img = {"dtype": "video" if video else "image", "shape": [SIZE, SIZE, 3], "names": ["height", "width", "channel"]}
    return {
        KEY: img,
        "observation.images.highres_image": dict(img),
        "structured_action": {"dtype": "float32", "shape": [8], "names": None},
        "action": {"dtype": "float32", "shape": [8], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def make_v21(root: Path, video: bool) -> Path:
    info = {
        "codebase_version": "v2.1", "robot_type": "franka", "fps": FPS, "chunks_size": 1000,
        "total_episodes": 2, "total_frames": sum(LENGTHS),
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4" if video else None,
        "features": features(video),
    }
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps(info))
    (root / "meta" / "episodes.jsonl").write_text(
        "".join(json.dumps({"episode_index": e, "tasks": [f"task {e}"], "length": n}) + "\n" for e, n in enumerate(LENGTHS)))
    start = 0
    for e, n in enumerate(LENGTHS):
        write_table(root / f"data/chunk-000/episode_{e:06d}.parquet", rows(e, start, embed=not video))
        if video:
            write_mp4(root / f"videos/chunk-000/{KEY}/episode_{e:06d}.mp4", [frame(e, i) for i in range(n)])
        start += n
    return root


def make_v30(root: Path) -> Path:
    info = {
        "codebase_version": "v3.0", "robot_type": "franka", "fps": FPS, "chunks_size": 1000,
        "total_episodes": 2, "total_frames": sum(LENGTHS),
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features(True),
    }
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps(info))
    both = {k: rows(0, 0, False)[k] + rows(1, LENGTHS[0], False)[k] for k in rows(0, 0, False)}
    # rows of a v3 file are not necessarily grouped: shuffle them to check the importer sorts and filters
    order = np.random.default_rng(0).permutation(sum(LENGTHS))
    write_table(root / "data/chunk-000/file-000.parquet", {k: [v[i] for i in order] for k, v in both.items()})
    write_mp4(root / f"videos/{KEY}/chunk-000/file-000.mp4", [frame(e, i) for e, n in enumerate(LENGTHS) for i in range(n)])
    v = f"videos/{KEY}/"
    meta = {
        "episode_index": [0, 1], "tasks": [["task 0"], ["task 1"]], "length": list(LENGTHS),
        "data/chunk_index": [0, 0], "data/file_index": [0, 0],
        "dataset_from_index": [0, LENGTHS[0]], "dataset_to_index": [LENGTHS[0], sum(LENGTHS)],
        v + "chunk_index": [0, 0], v + "file_index": [0, 0],
        v + "from_timestamp": [0.0, LENGTHS[0] / FPS], v + "to_timestamp": [LENGTHS[0] / FPS, sum(LENGTHS) / FPS],
    }
    path = root / "meta/episodes/chunk-000/file-000.parquet"
    path.parent.mkdir(parents=True)
    pq.write_table(pa.table(meta), path)
    return root


def check_imported(out: Path, tol: int) -> None:
    ds = EpisodeDataset(out)
    assert len(ds) == 2
    for e, ep in enumerate(ds):
        n = LENGTHS[e]
        assert ep.rgb.shape == (n, SIZE, SIZE, 3) and ep.actions.shape == (n - 1, 9)
        for i in range(n):
            assert np.abs(ep.rgb[i].astype(int) - frame(e, i)).max() <= tol, (e, i)
        a = ep.actions
        assert np.all(a[:3, 0] == 0) and np.all(a[3:, 0] == 1)
        np.testing.assert_allclose(a[:3, 1], -math.pi / 4, atol=1e-6)  # snapped (frame 1 was off by 0.01)
        np.testing.assert_allclose(a[:3, 3:6], np.array([structured(e, i)[2:5] for i in range(3)]), atol=1e-6)
        np.testing.assert_allclose(a[3:, 6:9], np.array([structured(e, i)[5:8] for i in range(3, n - 1)]), atol=1e-6)
        assert np.all(a[3:, 1:6] == 0) and np.all(a[:3, 6:] == 0)
        assert ep.task == f"task {e}" and ep.robot == "franka" and not ep.success
        assert ep.info["source"]["episode_index"] == e and ep.info["rotations_snapped"] == 1
        assert ep.info["placeholders"]["depth"] == 1.0 and np.all(ep.depth == 1.0)


def test_v21_embedded_images(tmp_path):
    root = make_v21(tmp_path / "ds", video=False)
    written = import_lerobot(root, tmp_path / "out", LeRobotImportConfig())
    assert len(written) == 2
    check_imported(tmp_path / "out", tol=0)


def test_v21_videos(tmp_path):
    root = make_v21(tmp_path / "ds", video=True)
    import_lerobot(root, tmp_path / "out", LeRobotImportConfig())
    check_imported(tmp_path / "out", tol=6)


def test_v30_concatenated_videos_and_cli(tmp_path, capsys):
    root = make_v30(tmp_path / "cmu_like")
    rc = main(["data", "import-lerobot", "--root", str(root), "--out", str(tmp_path / "out"), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["written"] == 2 and summary["total"] == 2
    check_imported(tmp_path / "out", tol=6)
    # a rerun resumes: nothing left to write
    assert main(["data", "import-lerobot", "--root", str(root), "--out", str(tmp_path / "out"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["written"] == 0


def test_import_resumes_after_an_interruption(tmp_path):
    root = make_v21(tmp_path / "ds", video=False)
    import_lerobot(root, tmp_path / "out", LeRobotImportConfig(max_episodes=1))
    assert len(EpisodeDataset(tmp_path / "out")) == 1
    assert len(import_lerobot(root, tmp_path / "out", LeRobotImportConfig())) == 1
    check_imported(tmp_path / "out", tol=0)


def test_missing_column_names_the_file_and_the_column(tmp_path):
    root = make_v21(tmp_path / "ds", video=False)
    with pytest.raises(DataFormatError, match=r"episode_000000\.parquet: column 'joint_action' missing"):
        import_lerobot(root, tmp_path / "out", LeRobotImportConfig(action_key="joint_action"))


def test_bad_mapping_and_bad_roots_are_clear_errors(tmp_path, capsys):
    root = make_v21(tmp_path / "ds", video=False)
    with pytest.raises(DataFormatError, match="modes must be 0 or 1"):
        import_lerobot(root, tmp_path / "out1", LeRobotImportConfig(action_map="mode=2,u=3,v=4"))
    with pytest.raises(ValueError, match="action_map"):
        LeRobotImportConfig(action_map="speed=1")
    with pytest.raises(DataFormatError, match="meta/info.json"):
        import_lerobot(tmp_path / "nothing", tmp_path / "out2")
    assert main(["data", "import-lerobot", "--root", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    assert "info.json" in capsys.readouterr().err


def test_export_then_import_round_trip(tmp_path, capsys):
    """Episodes recorded on the fake robot (swim.hardware) exported as LeRobot v3.0 come back with the same images,
    actions, task, camera and depth (to the millimetre) through the importer."""
    from swim.camera import Extrinsics, Intrinsics
    from swim.data.episodes import EpisodeWriter
    from swim.data.lerobot import export_lerobot
    from swim.hardware.backends import make_robot
    from swim.hardware.replay import write_frames
    from swim.hardware.episode import record_episode
    from swim.sim.rollout import make_policy

    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), np.full((64, 64), 0.6, np.float32)) for _ in range(3)]
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # a camera looking straight down
    write_frames(tmp_path / "frames", frames, Intrinsics.from_fovy(60.0, 64, 64), Extrinsics.from_rt(down, [0.5, 0.0, 0.65]))
    with make_robot("fake", camera="replay", frames=tmp_path / "frames") as robot:
        eps = [record_episode(robot, make_policy("random"), s, "veggies") for s in (0, 1)]
    writer = EpisodeWriter(tmp_path / "rd")
    for ep in eps:
        writer.append(ep)
    assert main(["data", "export-lerobot", "--episodes", str(tmp_path / "rd"), "--out", str(tmp_path / "lr"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    identity = "mode=0,roll=1,pitch=2,u=3,v=4,depth=5,dx=6,dy=7,dz=8"
    import_lerobot(tmp_path / "lr", tmp_path / "back", LeRobotImportConfig(action_key="action", action_map=identity))
    back = EpisodeDataset(tmp_path / "back")
    assert len(back) == 2
    for a, b in zip(eps, back):
        assert np.array_equal(a.rgb, b.rgb) and np.allclose(a.actions, b.actions) and b.task == "veggies"
        assert np.array_equal(a.intrinsics.to_array(), b.intrinsics.to_array())
        assert np.array_equal(a.extrinsics.T_base_cam, b.extrinsics.T_base_cam)
        assert np.abs(a.depth - b.depth).max() <= 0.0005 and b.info["placeholders"] == {}
    # the task strings are tasks.parquet's index (stored with pandas' metadata, as LeRobot writes it)
    import pyarrow.parquet as pq

    tasks = pq.read_table(tmp_path / "lr" / "meta" / "tasks.parquet")
    assert tasks.column("__index_level_0__").to_pylist() == ["veggies"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]
    with pytest.raises(DataFormatError, match="exists"):
        export_lerobot(eps, tmp_path / "lr")
