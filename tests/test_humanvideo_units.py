"""Fast unit tests of the generator's parts: EPIC naming, the noise model, configs, the plan, the grasp."""

from __future__ import annotations

import numpy as np
import pytest

from swim.config import ConfigError
from swim.video.detections import HandSide, HandState
from swim.humanvideo import epic
from swim.humanvideo.config import HumanVideoConfig, NoiseConfig
from swim.humanvideo.detector import NoisyDetector, boxes
from swim.humanvideo.generate import no_grasp, plan
from swim.humanvideo.motion import FrameState
from swim.humanvideo.scene import Pose


def test_epic_names_and_timestamps() -> None:
    assert epic.video_id(0, 0) == "P01_01" and epic.video_id(11, 8) == "P12_09"
    assert epic.frame_name(1) == "frame_0000000001.jpg"
    assert epic.timestamp(0) == "00:00:00.00"
    assert epic.timestamp(3725.456) == "01:02:05.46"
    r = epic.row("P03_02", 4, 101, 250, 50.0, "open", "drawer")
    assert list(r) == list(epic.COLUMNS)
    assert r["narration_id"] == "P03_02_4" and r["start_timestamp"] == "00:00:02.00" and r["stop_timestamp"] == "00:00:04.98"
    assert r["all_nouns"] == "['drawer']" and r["all_noun_classes"] == "[8]" and r["verb_class"] == "3"


def test_plan_and_no_grasp_fraction() -> None:
    cfg = HumanVideoConfig.preset("quick")
    specs = plan(23, cfg)
    assert [len(s.clips) for s in specs] == [5, 5, 5, 5, 3]
    assert [s.video_id for s in specs] == ["P01_01", "P01_02", "P01_03", "P01_04", "P02_01"]
    assert sorted(c for s in specs for c in s.clips) == list(range(23))
    flags = [no_grasp(c, 0.1) for c in range(200)]
    assert sum(flags) == 20 and sum(flags[:10]) == 1


def test_configs_validate_and_presets() -> None:
    assert HumanVideoConfig.preset("paper").fps == 50.0 and (HumanVideoConfig().width, HumanVideoConfig().height) == (456, 256)
    assert HumanVideoConfig.preset("quick").fps < 20
    with pytest.raises(ConfigError, match="fps"):
        HumanVideoConfig(fps=1.0)
    with pytest.raises(ConfigError, match="hand_miss"):
        NoiseConfig(hand_miss=1.5)
    cfg = HumanVideoConfig().with_overrides({"noise.wrong_side": "0.5", "width": "228"})
    assert cfg.noise.wrong_side == 0.5 and cfg.width == 228
    assert HumanVideoConfig.from_dict(cfg.to_dict()) == cfg


class _Labels:
    """Stand-in for SegmentationLabels: one object ``obj`` with label 3."""

    bodies = ["obj", "other"]
    kinds = {"obj": "free", "other": "door"}

    def label_of(self, body: str) -> int:
        return 3 + self.bodies.index(body)


def _scene_labels() -> np.ndarray:
    lab = np.zeros((40, 80), dtype=np.int32)
    lab[10:30, 10:30] = 1  # hand
    lab[12:28, 25:45] = 3  # the object in contact
    lab[0:8, 60:78] = 4  # another object
    lab[30:40, 0:10] = 2  # forearm: never part of the hand box
    return lab


def _state(contact: bool, near: bool = False) -> FrameState:
    return FrameState(1, Pose(np.zeros(3), np.eye(3)), "obj", contact, near, 0)


def test_boxes_from_labels() -> None:
    found = boxes(_scene_labels(), 5)
    assert set(found) == {1, 3, 4}
    b, n = found[1]
    assert (b.left, b.top, b.right, b.bottom) == (10 / 80, 10 / 40, 30 / 80, 30 / 40)
    assert n == 400 - (30 - 25) * (28 - 12)  # the object drawn over part of the hand


def test_clean_detector_reports_the_truth() -> None:
    det = NoisyDetector(_Labels(), NoiseConfig.clean(), "right", np.random.default_rng(0))
    d = det.detect("P01_01", _state(True), _scene_labels())
    assert len(d.hands) == 1 and len(d.objects) == 1
    h = d.hands[0]
    assert h.state == HandState.PORTABLE_OBJECT and h.side == HandSide.RIGHT
    assert (h.bbox.left, h.bbox.right) == (10 / 80, 30 / 80)
    assert np.isclose(h.object_offset.x, d.objects[0].bbox.center[0] - h.bbox.center[0])
    d = det.detect("P01_01", _state(False, near=True), _scene_labels())
    assert d.hands[0].state == HandState.NO_CONTACT and d.objects == []


@pytest.mark.parametrize(
    "field, check",
    [
        ("hand_miss", lambda d: not d.hands),
        ("wrong_side", lambda d: d.hands[0].side == HandSide.LEFT),
        ("contact_miss", lambda d: d.hands[0].state == HandState.NO_CONTACT and not d.objects),
        ("object_miss", lambda d: d.hands[0].state == HandState.PORTABLE_OBJECT and not d.objects),
        ("spurious_object", lambda d: any(abs(o.bbox.left - 60 / 80) < 0.05 for o in d.objects)),
    ],
)
def test_each_noise_acts(field: str, check) -> None:
    noise = NoiseConfig.clean().with_overrides({field: "1.0"})
    det = NoisyDetector(_Labels(), noise, "right", np.random.default_rng(1))
    assert check(det.detect("P01_01", _state(True), _scene_labels()))


def test_false_contact_rates_follow_the_config() -> None:
    noise = NoiseConfig.clean().with_overrides({"false_contact": "0.05", "false_contact_near": "0.4"})
    det = NoisyDetector(_Labels(), noise, "right", np.random.default_rng(2))
    far = np.mean([det.detect("v", _state(False), _scene_labels()).hands[0].state != HandState.NO_CONTACT for _ in range(2000)])
    near = np.mean([det.detect("v", _state(False, True), _scene_labels()).hands[0].state != HandState.NO_CONTACT
                    for _ in range(2000)])
    assert 0.03 < far < 0.07 and 0.35 < near < 0.45


def test_box_jitter_scales_with_the_box() -> None:
    noise = NoiseConfig.clean().with_overrides({"box_jitter": "0.1"})
    det = NoisyDetector(_Labels(), noise, "right", np.random.default_rng(3))
    lefts = np.array([det.detect("v", _state(False), _scene_labels()).hands[0].bbox.left for _ in range(2000)])
    # the left edge moves by N(0, 0.1 * box width) = N(0, 0.025) in normalised units
    assert abs(lefts.mean() - 10 / 80) < 0.003 and 0.02 < lefts.std() < 0.03


def test_truth_path_leaves_out_points_behind_the_camera() -> None:
    """A hand pulled back past the start camera's plane has no pixel: the truth path skips it instead of failing."""
    from types import SimpleNamespace

    from swim.humanvideo.generate import truth_record

    cam = Pose(np.zeros(3), np.eye(3))  # OpenCV axes: +z forward
    path = [(5, np.array([0.0, 0.0, 0.5])), (6, np.array([0.0, 0.0, 0.1])), (7, np.array([0.0, 0.0, -0.2]))]
    seg = SimpleNamespace(grasped=True, contact_frame=5, camera_start=cam, camera_contact=cam,
                          contact_world=[np.array([0.0, 0.0, 0.5])], hand_path_world=lambda: path, index=0,
                          start_frame=0, stop_frame=7, noun="door", verb="open", graspable=SimpleNamespace(kind="door"))
    rec = truth_record(seg, "P01_01", HumanVideoConfig())
    assert [p[0] for p in rec["hand_path"]] == [5, 6]
    assert rec["hand_path"][0][1:] == pytest.approx([0.5, 0.5])
