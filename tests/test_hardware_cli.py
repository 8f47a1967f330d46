"""The robot flags of `swim collect`, `swim robot` and `swim calibrate`, in process."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.cli.main import main  # noqa: E402


def test_collect_on_the_fake_robot_from_replayed_frames(tmp_path: Path, capsys) -> None:
    frames = tmp_path / "frames"
    assert main(["robot", "frames", "--task", "veggies", "--count", "2", "--out", str(frames)]) == 0
    args = ["collect", "--task", "veggies", "--policy", "random", "--robot", "fake", "--camera", "replay", "--frames", str(frames), "--json"]
    capsys.readouterr()
    assert main(args + ["--dry-run", str(tmp_path / "plan.png")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (tmp_path / "plan.png").is_file() and len(s["affordance_targets_base"]) >= 3 and not (tmp_path / "eps").exists()
    assert main(args + ["--episodes", "2", "--out", str(tmp_path / "eps")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["episodes"] == 2 and s["new"] == 2
    assert main(["collect", "--task", "veggies", "--policy", "random", "--robot", "fake"]) == 2
    assert "--episodes N and --out DIR are required" in capsys.readouterr().err


def test_robot_config_info_and_simulated_calibration(tmp_path: Path, capsys) -> None:
    from swim.hardware.backends import RobotConfig
    from swim.hardware.calibration import load_extrinsics

    cfg = tmp_path / "cell" / "robot.json"
    assert main(["robot", "config", "--robot", "stretch", "--out", str(cfg)]) == 0
    loaded = RobotConfig.load(cfg)
    assert loaded.robot == "stretch" and loaded.arm.limits.workspace_high[1] < 0  # the Stretch's arm reaches to -y
    capsys.readouterr()
    assert main(["robot", "info", "--robot", "fake"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["features"]["proprioception"]["shape"] == [7] and info["features"]["rgb"]["shape"] == [64, 64, 3]
    out = tmp_path / "cell" / "extrinsics.json"
    assert main(["calibrate", "--robot", "sim", "--poses", "8", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["error_m"] < 0.01 and s["error_deg"] < 1.0 and np.allclose(load_extrinsics(out).T_base_cam, s["T_base_cam"])
