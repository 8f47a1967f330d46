"""benchmarks/bench_device.py, the device check a GPU session runs: at the debug sizes on the CPU it times all
three parts with the real code, records the device and precision, writes its json, and names bad --parts."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench_device(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # it imports bench_worldmodel and bench_planning beside it
    return importlib.import_module("bench_device")


def test_debug_sizes_on_the_cpu(bench_device, tmp_path, capsys, one_torch_thread):
    out = bench_device.main(["--device", "cpu", "--preset", "debug", "--reps", "1", "--json", str(tmp_path / "d.json")])
    assert out["device"] == "cpu" and out["precision"]["resolved"] == "float32"  # the test session's auto
    assert set(out["seconds"]) == {"g", "w", "plan"} and all(s > 0 for s in out["seconds"].values())
    assert set(out["peak_memory_gib"]) == {"g", "w", "plan"} and all(m > 0 for m in out["peak_memory_gib"].values())
    assert out["sizes"]["w"] == {"encoder": "conv", "image_size": 16, "batch": [4, 4]}
    assert out["sizes"]["plan"]["population"] == 40 and out["sizes"]["g"]["image_size"] == 32
    assert json.loads((tmp_path / "d.json").read_text())["seconds"] == out["seconds"]
    assert "W training step" in capsys.readouterr().out


def test_bad_parts_are_named(bench_device):
    with pytest.raises(SystemExit, match="--parts 'w,gpu': choose from g, w, plan"):
        bench_device.main(["--device", "cpu", "--parts", "w,gpu"])
