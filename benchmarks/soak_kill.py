"""Soak: ``swim run`` killed with SIGKILL at random moments and restarted each time must finish with the
results of an uninterrupted run, with no temporary or lock file left and no finished stage recomputed.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/soak_kill.py --kills 20 --work /tmp/soak [--reference DIR]

The reference is an uninterrupted ``swim run --preset debug`` (made first unless ``--reference`` names one);
its duration sets the kill delays (uniform in 1 s .. duration / (kills + 5) + 4 s, seeded by ``--seed``), so
the kills land all over the run: during imports, inside every stage, between a write and its rename. Prints
one JSON object: kills, stages recomputed, leftovers, and whether results.json equals the reference's
(timings, which no two runs share, left out).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from swim.data.atomic import is_temporary
from swim.data.lock import LOCK

_DONE = re.compile(r"^\[stage\] (\S+): done")
_RUNNING = re.compile(r"^\[stage\] (\S+): running")


def _command(out: Path, preset: str) -> list[str]:
    return [sys.executable, "-m", "swim.cli.main", "run", "--preset", preset, "--out", str(out)]


def _attempt(out: Path, preset: str, log: Path, kill_after: float | None) -> tuple[bool, str]:
    """Run once (killed after ``kill_after`` s unless it ends first); returns (finished, its output)."""
    with open(log, "w") as fh:
        proc = subprocess.Popen(_command(out, preset), stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            proc.wait(timeout=kill_after)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the whole group: worker processes die with it
            proc.wait()
    text = log.read_text()
    if proc.returncode not in (0, -signal.SIGKILL):
        raise SystemExit(f"swim run failed (exit {proc.returncode}); see {log}")
    return proc.returncode == 0, text


def _results(out: Path) -> Any:
    """results.json without timings (seconds, per-second rates), which differ between any two runs."""
    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if not re.search(r"seconds|_s$|per_s|timing|elapsed|time", k)}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(json.loads(next(out.rglob("results.json")).read_text()))


def _leftovers(out: Path) -> list[str]:
    return [str(p.relative_to(out)) for p in out.rglob("*") if is_temporary(p.name) or p.name == LOCK]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="folder for the runs and their logs")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--preset", default="debug")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", type=Path, help="a finished uninterrupted run of the same preset")
    parser.add_argument("--reference-seconds", type=float, default=300.0, help="how long --reference took (sets the delays)")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    ref, ref_seconds = args.reference, args.reference_seconds
    if ref is None:
        ref = args.work / "reference"
        start = time.perf_counter()
        _attempt(ref, args.preset, args.work / "reference.log", None)
        ref_seconds = time.perf_counter() - start
    rng = random.Random(args.seed)
    soak = args.work / "soak"
    finished_stages: set[str] = set()
    recomputed: list[str] = []
    kills, attempts, finished = 0, 0, False
    delays = []
    while not finished:
        delay = rng.uniform(1.0, ref_seconds / (args.kills + 5) + 4.0) if kills < args.kills else None
        finished, text = _attempt(soak, args.preset, args.work / f"attempt{attempts:02d}.log", delay)
        attempts += 1
        lines = text.splitlines()
        for line in lines:
            m = _RUNNING.match(line)
            if m and m[1] in finished_stages:
                recomputed.append(m[1])
            m = _DONE.match(line)
            if m:
                finished_stages.add(m[1])
        if not finished:
            kills += 1
            delays.append(round(delay, 2))
    summary = {
        "preset": args.preset, "kills": kills, "attempts": attempts, "kill_delays_s": delays,
        "reference_seconds": round(ref_seconds, 1), "stages_recomputed": recomputed, "leftovers": _leftovers(soak),
        "reference_leftovers": _leftovers(ref), "results_equal": _results(soak) == _results(ref),
    }
    print(json.dumps(summary, indent=2))
    return 0 if summary["results_equal"] and not recomputed and not summary["leftovers"] else 1


if __name__ == "__main__":
    sys.exit(main())
