"""The scripts of examples/ run at the debug size on data the tests write in the real formats: G on a clip folder,
W on a LeRobot folder, an exported agent in a loop on the fake robot with replayed frames."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from swim.cli.main import main
from swim.data.episodes import EpisodeDataset
from swim.data.lerobot import export_lerobot
from swim.synthetic.handles import write_toy_clips
from swim.synthetic.squares import write_episodes

ROOT = Path(__file__).resolve().parents[1]
SWIM_LAYOUT = "mode=0,roll=1,pitch=2,u=3,v=4,depth=5,dx=6,dy=7,dz=8"  # what swim's LeRobot export writes


def example(name, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, str(ROOT / "examples" / name), *map(str, args)], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_train_affordance_on_a_clip_folder(tmp_path):
    write_toy_clips(tmp_path / "clips", 8)
    out = example("train_affordance.py", tmp_path / "clips", tmp_path / "g", "--preset", "debug")
    assert "grasp at (u, v)" in out
    assert Image.open(tmp_path / "g" / "prediction.png").size == (256, 256)


def test_finetune_on_a_lerobot_folder(tmp_path):
    episodes = EpisodeDataset(write_episodes(tmp_path / "eps", 3))
    export_lerobot(list(episodes), tmp_path / "lerobot")
    out = example("finetune_on_lerobot.py", tmp_path / "lerobot", tmp_path / "out", "--preset", "debug",
                  "--action-key", "action", "--action-map", SWIM_LAYOUT)
    assert "W trained" in out and len(EpisodeDataset(tmp_path / "out" / "episodes")) == 3
    imported = EpisodeDataset(tmp_path / "out" / "episodes")[0]
    assert np.array_equal(imported.actions, episodes[0].actions)
    assert (tmp_path / "out" / "rollouts.png").stat().st_size > 1000


def test_an_exported_agent_in_a_loop_on_the_fake_robot(debug_run, tmp_path):
    assert main(["robot", "frames", "--task", "cabinet", "--seed", "5", "--out", str(tmp_path / "frames")]) == 0
    goal = tmp_path / "goal.png"
    Image.fromarray(np.full((96, 128, 3), 90, np.uint8)).save(goal)
    out = example("agent_on_robot.py", debug_run / "agent", "--task", "cabinet", "--goal", goal,
                  "--frames", tmp_path / "frames", "--trials", "1")
    assert "trial 0:" in out and "actions" in out
