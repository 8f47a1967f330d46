"""Extraction on a tiny set from the synthetic human-video generator, against its ground truth."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.mark.slow  # renders with MuJoCo: ~6 s of CPU, a minute on a loaded machine
def test_extract_generated_clips(tmp_path: Path) -> None:
    gen = pytest.importorskip("swim.humanvideo.generate")
    from swim.extraction.evaluate import evaluate
    from swim.extraction.extract import ExtractionConfig
    from swim.extraction.pipeline import run_extraction
    from swim.humanvideo.config import HumanVideoConfig

    data = tmp_path / "hv"
    cfg = HumanVideoConfig.preset("debug").with_overrides({"width": "228", "height": "128"})
    gen.generate(data, 4, 1, cfg)
    s = run_extraction(data, tmp_path / "clips", ExtractionConfig(image_size=32, homography_stride=2))
    assert s["clips"] == 4 and s["kept"] >= 1, s
    m = evaluate(tmp_path / "clips", data)
    assert m["false_contact_fraction"] == 0.0
    assert m["contact_error_median"] < 0.05 and m["trajectory_error_median"] < 0.06, m
