"""The learned detector: whole-object labels, training and resume, one box per name from pixels, bad inputs, quality."""

import io
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.detection.base import DetectionError, Detections, box_iou  # noqa: E402
from swim.detection.config import DetectorConfig  # noqa: E402
from swim.detection.data import read_split  # noqa: E402
from swim.detection.learned import LearnedDetector  # noqa: E402
from swim.detection.train import load, train  # noqa: E402
from swim.planning.cem import torch_threads  # noqa: E402


def test_labels_box_whole_objects_never_the_part_that_moves():
    from swim.sim.env import SwimEnv
    from swim.sim.truth import object_vocabulary, render_labelled

    names = object_vocabulary()
    assert names == ("cabinet", "can", "carrot", "dishwasher", "drawer unit", "eggplant", "knife")
    r = render_labelled("drawer", [90000], 64, names)
    unit = r["boxes"][0, names.index("drawer unit")]
    assert r["visible"][0].tolist() == [n == "drawer unit" for n in names]  # the Stretch's drawer scene has only it
    env = SwimEnv("drawer", truth_boxes=True)
    try:
        part = env.reset(seed=90000)[0]["detection"][0]  # the stand-in's (noisy) box of the drawer's front
    finally:
        env.close()
    area = lambda b: (b[2] - b[0]) * (b[3] - b[1])  # noqa: E731
    assert area(unit) > 2.5 * area(part)  # the unit, not its front
    cab = render_labelled("cabinet", [90000], 64, names)
    assert cab["visible"][0, [names.index(n) for n in ("cabinet", "knife", "carrot", "eggplant")]].all()


def test_detector_trains_resumes_and_boxes_each_name(tmp_path, debug_detector, debug_detector_dir):
    from swim.eval.detector import write_renders

    cfg = DetectorConfig.preset("debug")
    write_renders(tmp_path / "r", ("cabinet", "drawer"), cfg)
    with torch_threads(1):
        train(cfg, tmp_path / "r", tmp_path / "a", stop_after=10, log=lambda s: None)  # killed after 10 steps
        train(cfg, tmp_path / "r", tmp_path / "a", log=lambda s: None)
        train(cfg, tmp_path / "r", tmp_path / "b", log=lambda s: None)
    (ma, _), (mb, _) = load(tmp_path / "a"), load(tmp_path / "b")
    assert all(np.array_equal(x.detach().numpy(), y.detach().numpy()) for x, y in zip(ma.state_dict().values(), mb.state_dict().values()))
    rgb = read_split(tmp_path / "r", "heldout", "cabinet")["images"][0]
    det = debug_detector.detect(rgb, ("knife", "cabinet"))
    assert det.names == ("knife", "cabinet") and det.boxes.shape == (2, 4) and det.scores.shape == (2,)
    assert np.all((det.boxes[:, 2] > det.boxes[:, 0]) & (det.boxes[:, 3] > det.boxes[:, 1]))
    assert np.array_equal(det.boxes, debug_detector.detect(rgb, ("knife", "cabinet")).boxes)  # deterministic
    big = debug_detector.detect(np.repeat(np.repeat(rgb, 5, 0), 5, 1), ("knife",))  # a camera's larger frame
    assert big.boxes.shape == (1, 4)
    with pytest.raises(DetectionError, match="does not know \\['mug'\\]"):
        debug_detector.detect(rgb, ("mug",))
    with pytest.raises(DetectionError, match="NaN"):
        debug_detector.detect(np.full((64, 64, 3), np.nan), ("knife",))
    with pytest.raises(DetectionError, match="non-empty names"):
        debug_detector.detect(rgb, ())


def test_bad_detector_folders_and_renders_are_refused_in_one_line(tmp_path, debug_detector_dir):
    from swim.training import checkpoint

    with pytest.raises(DetectionError, match="no such detector folder"):
        LearnedDetector.load(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(checkpoint.CheckpointError, match="no config.json"):
        LearnedDetector.load(tmp_path / "empty")
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(debug_detector_dir / "checkpoint", broken)
    data = (broken / "model.safetensors").read_bytes()
    (broken / "model.safetensors").write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(checkpoint.CheckpointError, match="model.safetensors"):
        LearnedDetector.load(broken)
    (tmp_path / "r").mkdir()
    buf = io.BytesIO()
    np.savez(buf, images=np.zeros((2, 16, 16, 3), np.uint8), boxes=np.zeros((2, 1, 4)))  # no 'visible', no 'names'
    (tmp_path / "r" / "train-x.npz").write_bytes(buf.getvalue())
    with pytest.raises(DetectionError, match="train-x.npz: no field 'visible'"):
        read_split(tmp_path / "r", "train")
    with pytest.raises(DetectionError, match="no heldout-<task>.npz"):
        read_split(tmp_path / "r", "heldout")


def test_detections_are_checked():
    with pytest.raises(DetectionError, match="NaN"):
        Detections(np.array([[0.1, 0.1, np.nan, 0.5]]), np.array([0.5]), ("can",))
    with pytest.raises(DetectionError, match="empty box"):
        Detections(np.array([[0.5, 0.1, 0.4, 0.5]]), np.array([0.5]), ("can",))
    with pytest.raises(DetectionError, match="one of each per name"):
        Detections(np.zeros((2, 4)) + [0, 0, 1, 1], np.array([0.5]), ("can",))
    assert box_iou(np.array([0, 0, 0.5, 0.5]), np.array([0.25, 0, 0.75, 0.5])) == pytest.approx(1 / 3)


def test_a_robot_with_a_detector_sees_its_boxes_of_the_tasks_objects(debug_detector):
    from swim.agents.perception import robot_for
    from swim.agents.region import RegionConfig, RegionError

    with robot_for("drawer", 64, RegionConfig(), debug_detector) as robot:
        obs = robot.reset(seed=90001)
        want = debug_detector.detect(robot.detector_frame(debug_detector.input_size), ("drawer unit",)).boxes
        assert np.array_equal(obs["detection"], want) and robot.features["detection"].shape == (1, 4)
        from swim import actions as A

        robot.execute(A.sample_cartesian(np.random.default_rng(0), 1, 0.02, robot.robot_spec)[0])
        assert np.array_equal(robot.observe()["detection"], want)  # found once at the reset, kept for the episode
    with pytest.raises(RegionError, match="needs a detector"):
        robot_for("drawer", 64, RegionConfig(), None)


def test_detect_draws_the_crops_that_collection_uses(tmp_path, debug_detector, debug_detector_dir, capsys):
    """`swim detector detect --crops`: G's crop of each region.part, the same the robot's episode starts with."""
    import json

    from PIL import Image

    from swim.agents.perception import robot_for
    from swim.agents.region import RegionConfig, task_region
    from swim.cli.main import main
    from swim.sim.env import render_goal
    from swim.sim.tasks.base import get_task

    out = tmp_path / "crops.png"
    assert main(["detector", "detect", "--detector", str(debug_detector_dir), "--task", "drawer", "--seed", "90001",
                 "--crops", "--json", "--out", str(out)]) == 0
    crops = json.loads(capsys.readouterr().out)["crops"]
    goal = render_goal(get_task("drawer"), 90001, 64)["rgb"]
    with robot_for("drawer", 64, RegionConfig(), debug_detector) as robot:
        obs = robot.reset(seed=90001)
        for part in ("object", "goal"):
            assert np.allclose(crops[f"part = {part}"], task_region(obs, goal, RegionConfig(part=part)), atol=1e-4)
    assert crops["part = object"] != crops["part = goal"]
    side = debug_detector.input_size * max(1, 384 // debug_detector.input_size)
    assert Image.open(out).size == (2 * side, side)  # the view and the goal image
    assert main(["detector", "detect", "--detector", str(debug_detector_dir), "--image", str(out), "--objects",
                 "knife", "--crops"]) == 2  # crops need a task's goal image


@pytest.mark.slow
def test_the_quick_detector_boxes_held_out_worlds(tmp_path):
    """The quick preset's detector (about 2 minutes on 2 cores): hit rate >= 0.9 at IoU 0.5 on held-out worlds."""
    from swim.eval.detector import make_detector
    from swim.sim.tasks.base import task_names

    s = make_detector(DetectorConfig.preset("quick"), tuple(task_names()), tmp_path / "d", log=lambda s: None)
    assert s["heldout"]["hit_rate"] >= 0.9 and s["heldout"]["centre_error"] < 0.05
    assert all(q["hit_rate"] >= 0.8 for q in s["heldout"]["per_task"].values())
