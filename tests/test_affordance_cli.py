"""``swim affordance`` end to end on the debug preset, and the same command under torchrun (slow)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
from PIL import Image

from swim.synthetic.handles import toy_clip, write_toy_clips
from swim.cli.main import main

SRC = str(Path(__file__).resolve().parents[1] / "src")


def test_train_evaluate_overlay(tmp_path, capsys) -> None:
    write_toy_clips(tmp_path / "train", 12, size=32, seed=1)
    write_toy_clips(tmp_path / "test", 6, size=32, seed=2)
    out = tmp_path / "G"
    argv = ["affordance", "train", "--clips", str(tmp_path / "train"), "--out", str(out), "--preset", "debug",
            "--set", "train.steps=4", "--set", "train.batch_size=4"]
    assert main(argv) == 0
    assert (out / "checkpoint" / "model.safetensors").exists() and (out / "metrics.jsonl").exists()
    capsys.readouterr()
    assert main(["affordance", "evaluate", "--model", str(out), "--clips", str(tmp_path / "test"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["clips"] == 6
    for key in ("keypoint_error", "trajectory_error", "baseline_keypoint_error_centre"):
        assert 0.0 <= result[key] < 1.5
    image = tmp_path / "view.png"
    Image.fromarray(toy_clip(np.random.default_rng(0), "v", 48).frames[0]).save(image)
    assert main(["affordance", "overlay", "--model", str(out), "--image", str(image), "--out", str(tmp_path / "o.png"), "-n", "8"]) == 0
    assert Image.open(tmp_path / "o.png").size == (48 * 4, 48 * 4)
    # bad input: an empty clip directory is a clean error, not a traceback
    (tmp_path / "empty").mkdir()
    assert main(["affordance", "train", "--clips", str(tmp_path / "empty"), "--out", str(tmp_path / "x"), "--preset", "debug"]) == 2
    assert "empty" in capsys.readouterr().err
    # in a simulated task: the overlay of the robot's view and the probe against random pixels in the crop
    assert main(["affordance", "overlay", "--model", str(out), "--task", "cabinet", "--out", str(tmp_path / "t.png")]) == 0
    assert Image.open(tmp_path / "t.png").size == (64 * 4, 64 * 4)
    capsys.readouterr()
    assert main(["affordance", "probe", "--model", str(out), "--task", "cabinet", "--episodes", "1", "--json"]) == 0
    probe = json.loads(capsys.readouterr().out)
    assert set(probe["tasks"]) == {"cabinet"}
    for key in ("contact_rate_affordance", "contact_rate_random"):
        assert probe[key] in (0.0, 1.0) and probe["tasks"]["cabinet"][key] == probe[key]


@pytest.mark.slow
def test_torchrun_two_processes(tmp_path) -> None:
    write_toy_clips(tmp_path / "train", 12, size=32, seed=1)
    out = tmp_path / "G"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29561", "-m", "swim",
           "affordance", "train", "--clips", str(tmp_path / "train"), "--out", str(out), "--preset", "debug",
           "--set", "train.steps=4", "--set", "train.batch_size=4", "--set", "train.checkpoint_every=2", "--set", "train.log_every=2"]
    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1", "SWIM_PROGRESS": "0"}
    subprocess.run(cmd, check=True, env=env, timeout=300, capture_output=True)
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [x["step"] for x in lines] == [2, 4] and all(np.isfinite(x["train/loss/total"]) for x in lines)
    from swim.training import checkpoint
    from swim.affordance import AffordanceModel, AffordanceConfig

    assert checkpoint.load(out / "checkpoint", AffordanceModel(AffordanceConfig.preset("debug").model)).step == 4
