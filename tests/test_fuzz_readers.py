"""Fuzz tier: every reader of a user-supplied file, fed generated damage (truncation at random offsets, flipped
bytes, empty files, wrong dtypes and shapes, NaN/inf, missing keys), raises only the project's errors
(:class:`swim.errors.SwimError`) or reads the file; never another exception type. Plus properties of the
hybrid-action validator and the safety layer. Each test is bounded (``max_examples``) so the tier stays fast."""

from __future__ import annotations

import io
import json
import pickle
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swim import actions as A
from swim.errors import SwimError

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# ---- damage ----------------------------------------------------------------------------------------------

@st.composite
def damaged(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` truncated at a random offset, with bytes flipped, zeroed, emptied or with garbage appended."""
    kind = draw(st.sampled_from(["truncate", "flip", "flip", "zero", "empty", "append"]))
    n = len(data)
    if kind == "empty" or n == 0:
        return b""
    if kind == "truncate":
        return data[: draw(st.integers(0, n - 1))]
    if kind == "append":
        return data + draw(st.binary(min_size=1, max_size=64))
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, n - 1))
        if kind == "zero":
            end = min(n, at + draw(st.integers(1, 64)))
            buf[at:end] = bytes(end - at)
        else:
            buf[at] ^= draw(st.integers(1, 255))
    return bytes(buf)


def only_project_errors(read: Callable[[], Any]) -> None:
    """Run ``read``; a SwimError is the expected refusal, success is fine too, anything else fails the test."""
    try:
        read()
    except SwimError:
        pass


@pytest.fixture(scope="module")
def work() -> Path:
    path = Path(tempfile.mkdtemp(prefix="swim-fuzz-"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


def _put(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# ---- npz records: episodes, clips, reward labels -----------------------------------------------------------

@pytest.fixture(scope="module")
def episode_dir(work: Path) -> Path:
    from swim.synthetic.squares import write_episodes

    return write_episodes(work / "episodes", 1, size=16, steps=(1, 2))


@pytest.fixture(scope="module")
def clip_dir(work: Path) -> Path:
    from swim.synthetic.squares import write_clips

    return write_clips(work / "clips", 1, size=16)


def _record(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    from swim.data.npz import Record

    with Record(path) as rec:
        return {k: rec[k] for k in rec.fields}, rec.meta


_odd_arrays = hnp.arrays(
    dtype=st.sampled_from([np.uint8, np.int64, np.float32, np.float64, np.bool_, np.dtype("U3")]),
    shape=hnp.array_shapes(min_dims=0, max_dims=4, max_side=4),
)
_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
                     max_leaves=8)


@st.composite
def mutated_fields(draw: st.DrawFn, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> tuple[dict, dict]:
    """A record's fields with one dropped, replaced by an array of another dtype/shape, or holding NaN/inf;
    or its metadata with a key dropped or set to any JSON value."""
    arrays, meta = {k: v.copy() for k, v in arrays.items()}, dict(meta)
    kind = draw(st.sampled_from(["drop", "replace", "nonfinite", "meta_drop", "meta_value"]))
    name = draw(st.sampled_from(sorted(arrays)))
    if kind == "drop":
        del arrays[name]
    elif kind == "replace":
        arrays[name] = draw(_odd_arrays)
    elif kind == "nonfinite":
        a = arrays[name].astype(np.float32) if arrays[name].dtype.kind not in "fU" else arrays[name]
        if a.dtype.kind == "f" and a.size:
            a.reshape(-1)[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        arrays[name] = a
    elif kind == "meta_drop" and meta:
        del meta[draw(st.sampled_from(sorted(meta)))]
    else:
        meta[draw(st.sampled_from(sorted(meta) or ["x"]))] = draw(_json)
    return arrays, meta


def _fuzz_record_bytes(reader: Callable[[Path], Any], source: Path, target: Path, data: st.DataObject) -> None:
    _put(target, data.draw(damaged(source.read_bytes())))
    only_project_errors(lambda: reader(target))


def _fuzz_record_fields(reader: Callable[[Path], Any], source: Path, target: Path, data: st.DataObject) -> None:
    from swim.data.npz import write_record

    arrays, meta = data.draw(mutated_fields(*_record(source)))
    target.parent.mkdir(exist_ok=True)
    write_record(target, arrays, meta)
    only_project_errors(lambda: reader(target))


@FUZZ
@given(data=st.data())
def test_episode_records_damaged_on_disk(episode_dir: Path, work: Path, data: st.DataObject) -> None:
    from swim.data.episodes import episode_paths, read_episode

    _fuzz_record_bytes(read_episode, episode_paths(episode_dir)[0], work / "bad" / "episode_000000.npz", data)


@FUZZ
@given(data=st.data())
def test_episode_records_with_wrong_fields(episode_dir: Path, work: Path, data: st.DataObject) -> None:
    from swim.data.episodes import episode_paths, read_episode

    _fuzz_record_fields(read_episode, episode_paths(episode_dir)[0], work / "badf" / "episode_000000.npz", data)


@FUZZ
@given(data=st.data())
def test_clip_records_damaged(clip_dir: Path, work: Path, data: st.DataObject) -> None:
    from swim.data.clips import clip_paths, read_clip

    source = clip_paths(clip_dir)[0]
    fuzz = _fuzz_record_bytes if data.draw(st.booleans()) else _fuzz_record_fields
    fuzz(read_clip, source, work / "badclip" / source.name, data)


@FUZZ
@given(data=st.data())
def test_format_json_damaged(episode_dir: Path, work: Path, data: st.DataObject) -> None:
    from swim.data.episodes import FORMAT, VERSION
    from swim.data.npz import check_format

    root = work / "fmt"
    _put(root / "format.json", data.draw(damaged((episode_dir / "format.json").read_bytes())))
    only_project_errors(lambda: check_format(root, FORMAT, VERSION))


@FUZZ
@given(data=st.data())
def test_reward_labels_damaged(episode_dir: Path, work: Path, data: st.DataObject) -> None:
    from swim.agents.rewards import load_labels
    from swim.data.episodes import episode_paths

    buf = io.BytesIO()
    np.savez(buf, paths=np.array([str(p) for p in episode_paths(episode_dir)]), backend=np.array("x"),
             r0=np.zeros(4, np.float32))
    target = _put(work / "labels" / "rewards.npz", data.draw(damaged(buf.getvalue())))
    only_project_errors(lambda: load_labels(target, [episode_dir]))


# ---- weights, checkpoints, configs ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def checkpoint_dir(work: Path) -> Path:
    from swim.hardware.safety import SafetyLimits
    from swim.training import checkpoint as ckpt

    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters())
    model(torch.ones(1, 3)).sum().backward()
    opt.step()
    ckpt.save(work / "ckpt", config=SafetyLimits(), model=model, optimizer=opt, step=3)
    return work / "ckpt"


@FUZZ
@given(data=st.data(), name=st.sampled_from(["model.safetensors", "state.pt", "config.json"]))
def test_checkpoint_files_damaged(checkpoint_dir: Path, work: Path, data: st.DataObject, name: str) -> None:
    from swim.nn.weights import read_state_dict
    from swim.hardware.safety import SafetyLimits
    from swim.training import checkpoint as ckpt

    target = work / "badckpt"
    shutil.copytree(checkpoint_dir, target, dirs_exist_ok=True)
    _put(target / name, data.draw(damaged((checkpoint_dir / name).read_bytes())))
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters())
    only_project_errors(lambda: ckpt.read_config(target, SafetyLimits))
    only_project_errors(lambda: ckpt.verify_weights(target))
    only_project_errors(lambda: ckpt.load(target, model, opt))
    if name == "model.safetensors":
        only_project_errors(lambda: read_state_dict(target / name))


@FUZZ
@given(data=st.data())
def test_pth_weight_files_damaged(work: Path, data: st.DataObject) -> None:
    from swim.nn.weights import read_state_dict

    buf = io.BytesIO()
    torch.save({"state_dict": torch.nn.Linear(3, 2).state_dict()}, buf)
    target = _put(work / "w" / "r3m.pth", data.draw(damaged(buf.getvalue())))
    only_project_errors(lambda: read_state_dict(target))


@FUZZ
@given(data=st.data())
def test_configs_damaged_or_with_wrong_values(work: Path, data: st.DataObject) -> None:
    from swim.worldmodel.config import WorldModelJobConfig

    text = json.dumps(WorldModelJobConfig.preset("debug").to_dict()).encode()
    if data.draw(st.booleans()):
        text = data.draw(damaged(text))
    else:
        d = json.loads(text)
        part = data.draw(st.sampled_from(sorted(d)))
        if isinstance(d[part], dict) and d[part]:
            d[part][data.draw(st.sampled_from(sorted(d[part])))] = data.draw(_json)
        else:
            d[part] = data.draw(_json)
        text = json.dumps(d).encode()
    target = _put(work / "cfg" / "config.json", text)
    only_project_errors(lambda: WorldModelJobConfig.load(target))


# ---- human video inputs: EPIC CSV, frames, detections; images -----------------------------------------

def _csv() -> bytes:
    from swim.video.annotations import COLUMNS

    row = ["P01_01_0", "P01", "P01_01", "00:00:01.00", "00:00:01.00", "00:00:02.00", "1", "20", "take cup", "take", "0",
           "cup", "1", "['cup']", "[1]"]
    return (",".join(COLUMNS) + "\n" + ",".join(f'"{v}"' if "," in v else v for v in row) + "\n").encode()


@FUZZ
@given(data=st.data())
def test_epic_csv_damaged(work: Path, data: st.DataObject) -> None:
    from swim.video.annotations import read_annotations

    target = _put(work / "epic" / "EPIC_100_train.csv", data.draw(damaged(_csv())))
    only_project_errors(lambda: read_annotations(target))


def _jpeg() -> bytes:
    import cv2

    ok, jpg = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8))
    assert ok
    return jpg.tobytes()


@FUZZ
@given(data=st.data())
def test_frames_and_goal_images_damaged(work: Path, data: st.DataObject) -> None:
    from swim.video.frames import read_image, read_jpeg

    target = _put(work / "frames" / "frame_0000000001.jpg", data.draw(damaged(_jpeg())))
    only_project_errors(lambda: read_jpeg(target))
    png = io.BytesIO()
    from PIL import Image

    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(png, format="PNG")
    goal = _put(work / "goal.png", data.draw(damaged(png.getvalue())))
    only_project_errors(lambda: read_image(goal, "--goal"))


@FUZZ
@given(data=st.data())
def test_detection_pickles_damaged(work: Path, data: st.DataObject) -> None:
    from swim.video.detections import (BBox, FloatVector, FrameDetections, HandDetection, HandSide, HandState,
                                       ObjectDetection, encode_frame, read_video_detections)

    hand = HandDetection(BBox(1, 2, 3, 4), 0.9, HandState.PORTABLE_OBJECT, FloatVector(0.1, 0.2), HandSide.RIGHT)
    frames = [FrameDetections("P01_01", i + 1, [hand], [ObjectDetection(BBox(2, 3, 4, 5), 0.8)]) for i in range(2)]
    blob = pickle.dumps([encode_frame(f) for f in frames], protocol=data.draw(st.sampled_from([2, 4])))
    target = _put(work / "det" / "P01" / "P01_01.pkl", data.draw(damaged(blob)))
    only_project_errors(lambda: read_video_detections(target, "P01_01"))


@FUZZ
@given(data=st.data())
def test_video_files_damaged(work: Path, data: st.DataObject) -> None:
    from test_lerobot_import import frame, write_mp4

    from swim.video.videofile import VideoFile

    src = work / "src.mp4"
    if not src.exists():
        write_mp4(src, [frame(0, i) for i in range(6)])
    target = _put(work / "vid" / "P01_01.MP4", data.draw(damaged(src.read_bytes())))
    only_project_errors(lambda: VideoFile(target).read_range(1, 4))


# ---- LeRobot --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lerobot_root(work: Path) -> Path:
    from test_lerobot_import import make_v21

    return make_v21(work / "lerobot", video=True)


@settings(FUZZ, max_examples=25)
@given(data=st.data(), name=st.sampled_from(["meta/info.json", "meta/episodes.jsonl",
                                              "data/chunk-000/episode_000000.parquet",
                                              "videos/chunk-000/observation.images.image/episode_000000.mp4"]))
def test_lerobot_files_damaged(lerobot_root: Path, work: Path, data: st.DataObject, name: str) -> None:
    from swim.data.lerobot import LeRobotImportConfig, iter_import

    root = work / "lr"
    shutil.rmtree(root, ignore_errors=True)
    shutil.copytree(lerobot_root, root)
    _put(root / name, data.draw(damaged((lerobot_root / name).read_bytes())))
    out = work / "lr-out"
    shutil.rmtree(out, ignore_errors=True)
    only_project_errors(lambda: next(iter_import(root, out, LeRobotImportConfig(max_episodes=1))))


# ---- properties: the hybrid-action validator and the safety layer ---------------------------------------

_floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(acts=hnp.arrays(np.float32, hnp.array_shapes(min_dims=1, max_dims=3, max_side=5), elements=_floats),
       robot=st.sampled_from([None, "franka", "stretch"]))
def test_action_validator_accepts_only_valid_actions(acts: np.ndarray, robot: str | None) -> None:
    spec = A.spec_for(robot) if robot else None
    try:
        out = A.validate(acts, spec)
    except A.ActionError:
        return
    assert out.shape == acts.shape and out.shape[-1] == A.DIM
    flat = out.reshape(-1, A.DIM)
    assert np.isin(flat[:, 0], A.MODES).all()
    used = A.mode_mask(flat[:, 0], spec)
    assert np.isfinite(flat[used]).all()
    aff = flat[:, 0] == A.MODE_AFFORDANCE
    assert ((flat[aff, 3:5] >= 0) & (flat[aff, 3:5] <= 1)).all() and (flat[aff, 5] > 0).all()


@settings(max_examples=100, deadline=None, derandomize=True)
@given(value=st.one_of(st.text(max_size=4), st.lists(st.text(max_size=2), max_size=10), _json))
def test_action_validator_refuses_non_numeric_input_with_its_error(value: Any) -> None:
    try:
        A.validate(value)
    except A.ActionError:
        pass


class _Driver:
    def __init__(self, position: np.ndarray) -> None:
        self.position, self.rotation = position, np.zeros(3)
        self.sent: list[tuple[np.ndarray, np.ndarray, float]] = []

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.position, self.rotation

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        self.sent.append((position, rotation, duration))

    def set_gripper(self, closed: bool) -> None:
        pass


@settings(max_examples=300, deadline=None, derandomize=True)
@given(target=st.one_of(hnp.arrays(np.float64, st.sampled_from([(3,), (2,), (4,), (3, 1)]), elements=st.floats(-2, 2)),
                        hnp.arrays(np.float64, (3,), elements=st.floats(allow_nan=True, allow_infinity=True))),
       rotation=hnp.arrays(np.float64, (3,), elements=st.floats(-7, 7)), duration=st.floats(0, 5))
def test_safety_layer_sends_only_commands_within_its_limits(target: np.ndarray, rotation: np.ndarray, duration: float) -> None:
    from swim.hardware.safety import SafeArm, SafetyError, SafetyLimits

    limits = SafetyLimits()
    start = (np.asarray(limits.workspace_low) + np.asarray(limits.workspace_high)) / 2
    drv = _Driver(start)
    arm = SafeArm(drv, limits)
    try:
        used = arm.move_to(target, rotation, duration)
    except SafetyError:
        assert drv.sent == []  # nothing reached the robot
        return
    (p, r, d), = drv.sent
    assert d == used >= max(duration, limits.min_duration)
    assert np.all(p >= limits.workspace_low) and np.all(p <= limits.workspace_high)
    dist = float(np.linalg.norm(p - start))
    assert dist <= limits.max_step and dist / d <= limits.max_linear_speed + 1e-9
    turn = float(np.max(np.abs(np.angle(np.exp(1j * r)))))
    assert turn / d <= limits.max_angular_speed + 1e-9
