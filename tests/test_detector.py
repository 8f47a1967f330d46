"""The simulator-truth stand-in (privileged, an ablation) and G's regions: boxes of visible parts, goal-difference
regions, square crops."""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.agents.region import RegionConfig, RegionError, goal_region, square_crop, task_region  # noqa: E402
from swim.camera import project  # noqa: E402
from swim.sim.env import SwimEnv  # noqa: E402


@pytest.mark.parametrize("task", ["knife", "drawer", "veggies"])
def test_detection_boxes_the_visible_target(task):
    env = SwimEnv(task, image_size=64, truth_boxes=True)
    try:
        obs, info = env.reset(seed=100001)
        again, _ = env.reset(seed=100001)
        seg = env.world.renderer.segment(env.world.data, env.world.camera_id)
    finally:
        env.close()
    boxes = obs["detection"]
    assert boxes.shape == (2 if task == "veggies" else 1, 4)  # one box per visible object
    u0, v0, u1, v1 = boxes[0]
    assert np.array_equal(obs["detection"], again["detection"])  # the same boxes for a world seed
    assert 0 <= u0 < u1 <= 1 and 0 <= v0 < v1 <= 1 and (u1 - u0) * (v1 - v0) < 0.25
    m = env.world.model
    ids = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name in env.task.targets()]
    rows, cols = np.nonzero(np.isin(seg, ids))
    assert len(rows) > 0  # the target is visible in the segmentation
    inside = (cols + 0.5) / 64 >= u0 - 0.1, (cols + 0.5) / 64 <= u1 + 0.1
    assert np.mean(inside[0] & inside[1]) > 0.3  # the (noisy) box covers the target's pixels
    if task == "veggies":  # the goal picks the detection of the vegetable it shows lifted
        env = SwimEnv(task, image_size=64, truth_boxes=True)
        try:
            obs, info = env.reset(seed=100001)
            box = task_region(obs, env.goal_image(), RegionConfig(source="truth"))
            lifted = env.task.target_name(env.world)  # the vegetable the goal (the oracle) lifts
        finally:
            env.close()
        uv, _ = project(info["privileged"][f"{lifted}_pos"], env.world.intrinsics(), env.world.extrinsics())
        assert box[0] <= uv[0] <= box[2] and box[1] <= uv[1] <= box[3]
    else:  # the one target's point projects into the box, up to the detector's noise
        uv, _ = project(info["privileged"]["target_pos"], env.world.intrinsics(), env.world.extrinsics())
        assert u0 - 0.1 <= uv[0] <= u1 + 0.1 and v0 - 0.1 <= uv[1] <= v1 + 0.1


def test_goal_region_and_square_crops():
    rgb = np.zeros((32, 32, 3), np.uint8)
    goal = rgb.copy()
    goal[10:14, 20:26] = 200  # what the goal changes
    goal[2, 2] = 255  # a single flickering pixel is no change
    assert goal_region(rgb, goal, 24) == (20 / 32, 10 / 32, 26 / 32, 14 / 32)
    assert goal_region(rgb, rgb, 24) is None
    crop = square_crop((0.9, 0.9, 1.0, 1.0), 1.5, 0.3)
    assert crop[2] == pytest.approx(1.0) and crop[2] - crop[0] == pytest.approx(0.3)  # shifted inside the image
    box = task_region({"rgb": rgb}, goal, RegionConfig(source="goal"))
    assert box[2] - box[0] == pytest.approx(box[3] - box[1]) and box[0] <= 20 / 32 and box[2] >= 26 / 32
    assert task_region({"rgb": rgb}, goal, RegionConfig(source="none")) is None
    with pytest.raises(RegionError, match="truth_boxes=True"):
        task_region({"rgb": rgb}, goal, RegionConfig(source="truth"))
    with pytest.raises(RegionError, match="goal image"):
        task_region({"rgb": rgb}, None, RegionConfig(source="goal"))


def test_the_goal_part_of_a_detected_box_centres_the_crop_where_the_goal_differs():
    rgb = np.zeros((64, 64, 3), np.uint8)
    goal = rgb.copy()
    goal[10:14, 30:40] = 200  # the goal moved the top of the object (the drawer's front of a drawer unit)
    obs = {"rgb": rgb, "detection": np.array([[0.25, 0.125, 0.75, 0.875]])}  # the whole object's box
    whole = task_region(obs, goal, RegionConfig(source="truth"))
    part = task_region(obs, goal, RegionConfig(source="truth", part="goal"))
    assert (whole[1] + whole[3]) / 2 == pytest.approx(0.5)  # centred on the object
    assert (part[1] + part[3]) / 2 < 0.35 and part[0] <= 30 / 64 and part[2] >= 40 / 64  # on the part that changes
    with pytest.raises(RegionError, match="region.part = goal needs the goal image"):
        task_region(obs, None, RegionConfig(source="truth", part="goal"))
