"""``swim humanvideo generate`` and ``montage`` end to end on a tiny set."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2

from swim.cli.main import main


def test_generate_and_montage_from_the_cli(tmp_path: Path, capsys) -> None:
    out = tmp_path / "hv"
    rc = main(["humanvideo", "generate", "--out", str(out), "--clips", "2", "--seed", "5", "--preset", "debug",
               "--size", "96x64", "--fps", "6"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["clips"] == 2 and summary["videos"] == 1
    assert json.loads((out / "generator.json").read_text())["config"]["fps"] == 6.0
    img = cv2.imread(str(out / "P01" / "rgb_frames" / "P01_01" / "frame_0000000001.jpg"))
    assert img.shape == (64, 96, 3)
    with open(out / "EPIC_100_train.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["narration_id"] for r in rows] == ["P01_01_0", "P01_01_1"]
    png = tmp_path / "m.png"
    assert main(["humanvideo", "montage", "--root", str(out), "--narration-id", "P01_01_0", "--out", str(png)]) == 0
    assert cv2.imread(str(png)).shape[1] == 3 * 48


def test_bad_arguments_are_clear_errors(tmp_path: Path, capsys) -> None:
    assert main(["humanvideo", "generate", "--out", str(tmp_path), "--clips", "1", "--size", "big"]) == 2
    assert "--size 'big': expected WxH" in capsys.readouterr().err
    assert main(["humanvideo", "generate", "--out", str(tmp_path), "--clips", "0", "--preset", "debug"]) == 2
    assert "clips = 0" in capsys.readouterr().err
    assert main(["humanvideo", "generate", "--out", str(tmp_path), "--clips", "1", "--set", "noise.hand_miss=2"]) == 2
    assert "hand_miss" in capsys.readouterr().err
