"""benchmarks/bench_micro_batch.py at the debug sizes: W's step at the preset's batch in micro-batches and one
micro-batch's step alone, timed, with their peak memory, through the trainer's own accumulation."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_debug_sizes(monkeypatch, tmp_path, one_torch_thread):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    bench = importlib.import_module("bench_micro_batch")
    out = bench.main(["--preset", "debug", "--micro", "2", "--reps", "1", "--json", str(tmp_path / "m.json")])
    assert out["batch"] == [4, 4] and out["micro_batch"] == 2
    for part in ("step", "one_micro_batch"):
        assert out[part]["seconds"] > 0 and out[part]["peak_memory_gib"] > 0
    assert json.loads((tmp_path / "m.json").read_text())["step"] == out["step"]
