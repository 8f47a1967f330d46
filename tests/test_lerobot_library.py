"""swim's LeRobot export read by the lerobot library itself, and a dataset the lerobot library wrote imported by swim.

The lerobot library needs Python >= 3.12 and its own torch, so it runs in a separate interpreter: set
SWIM_LEROBOT_PYTHON to the python of a virtual environment with ``pip install "lerobot[dataset]"`` (docs/planning.md
says how). Without it these tests skip; they are marked slow.
"""

import json
import os
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.data.episodes import EpisodeDataset, EpisodeWriter
from swim.data.lerobot import LeRobotImportConfig, export_lerobot, import_lerobot

PYTHON = os.environ.get("SWIM_LEROBOT_PYTHON", "")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not PYTHON, reason="SWIM_LEROBOT_PYTHON names no interpreter with the lerobot library")]
SWIM_LAYOUT = "mode=0,roll=1,pitch=2,u=3,v=4,depth=5,dx=6,dy=7,dz=8"


def lerobot(script: str, *args: str) -> dict:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "PYTHONPATH": ""}
    out = subprocess.run([PYTHON, "-c", textwrap.dedent(script), *args], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def recorded_episodes(tmp_path: Path) -> list:
    """Two episodes of the fake robot with a replayed RGB-D camera looking down at the table."""
    from swim.hardware.backends import make_robot
    from swim.hardware.episode import record_episode
    from swim.hardware.replay import write_frames
    from swim.sim.rollout import make_policy

    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), rng.uniform(0.4, 0.9, (64, 64)).astype(np.float32))
              for _ in range(3)]
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    write_frames(tmp_path / "frames", frames, Intrinsics.from_fovy(60.0, 64, 64), Extrinsics.from_rt(down, [0.5, 0.0, 0.65]))
    with make_robot("fake", camera="replay", frames=tmp_path / "frames") as robot:
        return [record_episode(robot, make_policy("random"), s, task) for s, task in ((0, "veggies"), (1, "open the drawer"))]


def test_the_lerobot_library_reads_the_export(tmp_path):
    eps = recorded_episodes(tmp_path)
    export_lerobot(eps, tmp_path / "lr")
    got = lerobot("""
        import json, sys
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
        ds = LeRobotDataset("local/swim_export", root=sys.argv[1])
        items = [ds[i] for i in range(len(ds))]
        print(json.dumps({
            "frames": len(ds), "episodes": ds.num_episodes,
            "task": [it["task"] for it in items],
            "action": [it["action"].tolist() for it in items],
            "image": [(it["observation.images.image"] * 255).round().to(int).tolist() for it in items[:2]],
            "depth": [it["observation.images.depth"].tolist() for it in items[:2]],
            "intrinsics": items[0]["observation.camera.intrinsics"].tolist(),
            "extrinsics": items[0]["observation.camera.extrinsics"].tolist(),
        }))
    """, str(tmp_path / "lr"))
    n = [e.rgb.shape[0] for e in eps]
    assert got["frames"] == sum(n) and got["episodes"] == 2
    assert got["task"] == ["veggies"] * n[0] + ["open the drawer"] * n[1]
    acts = np.asarray(got["action"], np.float32)
    assert np.array_equal(acts[: n[0] - 1], eps[0].actions) and np.array_equal(acts[n[0]: n[0] + n[1] - 1], eps[1].actions)
    for f in range(2):
        assert np.array_equal(np.asarray(got["image"][f]).transpose(1, 2, 0), eps[0].rgb[f])
        assert np.abs(np.asarray(got["depth"][f])[0] / 1000.0 - eps[0].depth[f]).max() <= 0.0005  # millimetres
    # the library hands numeric features over as float32 tensors
    assert np.allclose(got["intrinsics"], eps[0].intrinsics.to_array(), rtol=1e-6)
    assert np.allclose(np.asarray(got["extrinsics"]).reshape(4, 4), eps[0].extrinsics.T_base_cam, rtol=1e-6, atol=1e-7)


def test_swim_imports_a_dataset_the_lerobot_library_wrote(tmp_path):
    rng = np.random.default_rng(1)
    images = rng.integers(0, 255, (2, 5, 48, 48, 3), dtype=np.uint8)
    # a grasp, a waypoint and three Cartesian deltas an episode, the last frame's action never executed
    actions = np.stack([np.concatenate([A.affordance(A.sample_pixel(rng, 2), np.full(2, 0.7)), A.sample_cartesian(rng, 3)])
                        for _ in range(2)]).astype(np.float32)
    np.save(tmp_path / "images.npy", images)
    np.save(tmp_path / "actions.npy", actions)
    lerobot("""
        import json, sys
        import numpy as np
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
        root, images, actions = sys.argv[1], np.load(sys.argv[2]), np.load(sys.argv[3])
        features = {"observation.images.image": {"dtype": "image", "shape": [48, 48, 3], "names": ["height", "width", "channels"]},
                    "action": {"dtype": "float32", "shape": [9], "names": None}}
        ds = LeRobotDataset.create("local/written_by_lerobot", fps=10, features=features, root=root, use_videos=False)
        for e, task in enumerate(["cabinet", "drawer"]):
            for f in range(images.shape[1]):
                ds.add_frame({"observation.images.image": images[e, f], "action": actions[e, f], "task": task})
            ds.save_episode()
        ds.finalize()
        print(json.dumps({"episodes": ds.num_episodes}))
    """, str(tmp_path / "lr"), str(tmp_path / "images.npy"), str(tmp_path / "actions.npy"))
    import_lerobot(tmp_path / "lr", tmp_path / "back", LeRobotImportConfig(action_key="action", action_map=SWIM_LAYOUT))
    back = EpisodeDataset(tmp_path / "back")
    assert [e.task for e in back] == ["cabinet", "drawer"]
    for e in range(2):
        assert np.array_equal(back[e].rgb, images[e]) and np.allclose(back[e].actions, actions[e, :-1])
        assert back[e].info["placeholders"]["depth"] == 1.0  # no depth in that data set: flagged, not invented silently
    EpisodeWriter(tmp_path / "again").append(back[0])  # a valid swim episode
