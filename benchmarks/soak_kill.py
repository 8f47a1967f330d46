"""Soak: ``swim run`` killed with SIGKILL at random moments and restarted each time must finish with the
results of an uninterrupted run, with no temporary or lock file left and no finished stage recomputed.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/soak_kill.py --kills 20 --work /tmp/soak [--reference DIR]

The reference is an uninterrupted ``swim run --preset debug`` (made first unless ``--reference`` names one).
Its stages (``stages/*/stage.json``: order and seconds) give a timeline; ``--kills`` moments are drawn uniformly
over it (seeded by ``--seed``) and sorted, each naming a stage S (longer stages draw more kills). Attempt k runs
until its output says S is running (or has passed it), then a random quarter of S's reference duration at most
(stages run up to ~3x faster or slower with the machine's load, so a later offset could miss the run's end), and
is killed with its whole process group; so kills land in every stage, between a write and its rename, and (when S
resumes from a checkpoint and ends sooner) in the stages after it. A last attempt runs to the end. Prints one JSON object: kills, the stage each
landed in, stages recomputed (a stage that printed ``done`` and later ran again), leftovers (temporaries and
lock files after the last attempt), and whether results.json equals the reference's (timings, which no two
runs share, left out).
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

from swim.atomic import is_temporary
from swim.data.lock import LOCK

_STAGE = re.compile(r"^\[stage\] (\S+): (running|done|cached)")


def _command(out: Path, preset: str) -> list[str]:
    return [sys.executable, "-m", "swim.cli.main", "run", "--preset", preset, "--out", str(out)]


def _timeline(ref: Path) -> list[tuple[str, float]]:
    """(stage, seconds) of the reference run in the order they finished."""
    markers = sorted((ref / "stages").glob("*/stage.json"), key=lambda p: p.stat().st_mtime)
    return [(p.parent.name, float(json.loads(p.read_text())["seconds"])) for p in markers]


def _events(log: Path) -> list[tuple[str, str]]:
    return [(m[1], m[2]) for m in map(_STAGE.match, log.read_text().splitlines()) if m]


def _attempt(out: Path, preset: str, log: Path, target: tuple[str, float] | None, order: list[str]) -> bool:
    """Run once; with ``target = (stage, offset)`` kill it ``offset`` s after that stage is reached. True: it finished."""
    with open(log, "w") as fh:
        proc = subprocess.Popen(_command(out, preset), stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})  # what it printed survives the kill
        if target is not None:
            stage, offset = target
            later = set(order[order.index(stage):])
            while proc.poll() is None and not any(s in later for s, _ in _events(log)):
                time.sleep(0.1)
            try:
                proc.wait(timeout=offset)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)  # the whole group: worker processes die with it
        proc.wait()
    if proc.returncode not in (0, -signal.SIGKILL):
        raise SystemExit(f"swim run failed (exit {proc.returncode}); see {log}")
    return proc.returncode == 0


def _results(out: Path) -> Any:
    """results.json without timings (seconds, per-second rates), which differ between any two runs."""
    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if not re.search(r"seconds|_s$|per_s|timing|elapsed|time", k)}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(json.loads((out / "report" / "results.json").read_text()))


def _leftovers(out: Path) -> list[str]:
    return [str(p.relative_to(out)) for p in out.rglob("*") if is_temporary(p.name) or p.name == LOCK]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="folder for the runs and their logs")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--preset", default="debug")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", type=Path, help="a finished uninterrupted run of the same preset")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    ref = args.reference
    if ref is None:
        ref = args.work / "reference"
        _attempt(ref, args.preset, args.work / "reference.log", None, [])
    timeline = _timeline(ref)
    order = [s for s, _ in timeline]
    starts = [sum(d for _, d in timeline[:i]) for i in range(len(timeline))]
    rng = random.Random(args.seed)
    moments = sorted(rng.uniform(0, starts[-1] + timeline[-1][1]) for _ in range(args.kills))
    targets = []
    for t in moments:
        i = max(i for i, s in enumerate(starts) if s <= t)
        targets.append((order[i], round(rng.uniform(0, 0.25 * timeline[i][1]), 2)))
    soak = args.work / "soak"
    finished_stages: set[str] = set()
    recomputed: list[str] = []
    landed: list[str] = []
    attempt = 0
    for target in [*targets, None]:
        log = args.work / f"attempt{attempt:02d}.log"
        finished = _attempt(soak, args.preset, log, target, order)
        attempt += 1
        events = _events(log)
        for stage, what in events:
            if what == "running" and stage in finished_stages:
                recomputed.append(stage)
            if what == "done":
                finished_stages.add(stage)
        if target is not None and not finished:
            running = [s for s, w in events if w == "running"]
            done = {s for s, w in events if w == "done"}
            landed.append(running[-1] if running and running[-1] not in done else "between stages")
        if finished:
            break
    summary = {
        "preset": args.preset, "kills": len(landed), "attempts": attempt, "targets": targets, "landed_in": landed,
        "stages_recomputed": recomputed, "leftovers": _leftovers(soak), "reference_leftovers": _leftovers(ref),
        "results_equal": _results(soak) == _results(ref),
    }
    print(json.dumps(summary, indent=2))
    return 0 if summary["results_equal"] and not recomputed and not summary["leftovers"] else 1


if __name__ == "__main__":
    sys.exit(main())
