"""The behaviour guard of refactors: ``swim run --preset debug`` gives the same results.json, the same trained
weights and the same robot episodes as the code the golden file was made with.

Golden: ``tests/data/debug_run/<cpu kind>.json`` (one per CPU kind, :func:`golden_path`) holds the run's results.json without its run-dependent fields (:func:`stable`)
and the sha256 of every trained checkpoint (``model.safetensors``) and every executed episode (``episode_*.npz``,
``first_plan.npz``) under ``OUT/stages``. It is made from main's code with

    PYTHONPATH=src python tests/test_debug_run_identity.py

which runs the debug preset the way the test does and writes this CPU kind's file. Regenerate it that way only where a change
of behaviour is intended (and say so in the commit: `git log tests/data/debug_run` lists each), or where the versions recorded in it differ from the installed
ones (the test skips then, saying so).

Run-dependent, hence left out: wall-clock seconds (``timings``, ``*_seconds*``), package versions
(``settings.versions``) and the source's fingerprint (``code``, another with every commit). Two runs of the same code agree on everything else, byte for byte. What the run pins so that
this holds on any machine: one torch thread (with two, G's weights differ from one thread's: float sums in another
order), the CPU (no GPU), float32 wherever precision is ``auto`` (``SWIM_PRECISION``) and aten's float32 linears
(``SWIM_FLOAT32_GEMM``: oneDNN's sum in another order), without the user's precision cache. Another CPU kind rounds
differently (torch's AVX-512 kernels sum in another order than its AVX2 ones; the Zen 3 and the Zen 5 golden differ),
so each kind has its own file, named by the CPU with its family and model and by torch's CPU capability; on a kind
without one the test skips, saying how to make it from main's code.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN_DIR = ROOT / "tests" / "data" / "debug_run"
#: the stage files that must be byte-identical: trained weights and what the robot executed
ARTIFACTS = ("**/model.safetensors", "**/episode_*.npz", "**/first_plan.npz")


def run_debug(out: Path) -> dict[str, Any]:
    """Run ``swim run --preset debug`` into ``out`` with threads, device and precision pinned; the golden's content."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": "", "SWIM_PRECISION": "float32", "SWIM_FLOAT32_GEMM": "aten",
           "SWIM_PRECISION_CACHE": str(out.parent / "precision.json"), "SWIM_PROGRESS": "0"}
    cmd = [sys.executable, "-m", "swim", "run", "--preset", "debug", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((out / "report" / "results.json").read_text())
    stages = out / "stages"
    files = {str(p.relative_to(stages)): hashlib.sha256(p.read_bytes()).hexdigest()
             for pattern in ARTIFACTS for p in stages.glob(pattern)}
    return {"versions": results["settings"]["versions"], "results": stable(results), "files": dict(sorted(files.items()))}


def golden_path() -> Path:
    """This CPU kind's golden, e.g. ``debug_run/amd-epyc-family-25-model-1-avx2.json``."""
    from swim import machine

    slug = re.sub(r"[^a-z0-9]+", "-", f"{machine.cpu_name()} {machine.cpu_capability()}".lower()).strip("-")
    return GOLDEN_DIR / f"{slug}.json"


def stable(value: Any) -> Any:
    """``value`` (results.json's content) without the run-dependent fields: ``timings``, ``machine`` (the CPU and
    threads), ``code`` (the source's fingerprint: another with every commit), every key naming seconds, and ``settings.versions`` (kept beside it in the golden, to tell when it no longer applies)."""
    if isinstance(value, dict):
        return {k: stable(v) for k, v in value.items()
                if k not in ("timings", "peak_memory", "versions", "machine", "code") and "seconds" not in k}
    if isinstance(value, list):
        return [stable(v) for v in value]
    return value


@pytest.mark.slow
def test_debug_run_matches_the_golden(tmp_path):
    path = golden_path()
    if not path.is_file():
        pytest.skip(f"no golden for this CPU kind ({path.name}; made for: {', '.join(sorted(p.name for p in GOLDEN_DIR.glob('*.json')))}): "
                    f"make one from main's code (`PYTHONPATH=src python {Path(__file__).relative_to(ROOT)}`)")
    golden = json.loads(path.read_text())
    now = run_debug(tmp_path / "run")
    if now["versions"] != golden["versions"]:
        pytest.skip(f"golden made with {golden['versions']}, installed {now['versions']}: regenerate it from main's code "
                    f"(`PYTHONPATH=src python {Path(__file__).relative_to(ROOT)}`)")
    assert now["results"] == golden["results"]
    assert now["files"] == golden["files"]


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = golden_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(run_debug(Path(tmp) / "run"), indent=1, sort_keys=True) + "\n")
    print(f"wrote {path}")
