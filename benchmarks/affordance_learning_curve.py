"""Held-out keypoint error of G against the number of training clips (the issue's table).

    PYTHONPATH=src python benchmarks/affordance_learning_curve.py --work DIR [--clips CLIPS] [--test TEST]
        [--sizes 16,64,256,1000] [--steps 300] [--preset quick]

Without ``--clips`` it writes toy clips (swim.synthetic.handles; NOT the synthetic human set) to DIR. For each
size N it trains G on the first N clips (a sub-directory of links, so the same clips nest) and evaluates on
the held-out set; reruns resume finished runs. Prints one JSON line per size and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from swim.affordance import AffordanceConfig, load
from swim.affordance.evaluate import evaluate
from swim.synthetic.handles import write_toy_clips
from swim.affordance.train import train
from swim.data.clips import ClipDataset, shard_dir
from swim.data.npz import write_format


def subset(source: Path, n: int, dest: Path) -> Path:
    """A clip directory holding links to the first ``n`` clips of ``source``."""
    paths = ClipDataset(source).require_nonempty().paths
    if n > len(paths):
        raise ValueError(f"--sizes asks for {n} clips but {source} holds {len(paths)}")
    write_format(dest, "swim.clips", 1, subset_of=str(source), clips=n)
    shard = shard_dir(dest, 0)
    shard.mkdir(parents=True, exist_ok=True)
    for i, p in enumerate(paths[:n]):
        link = shard / f"{i:06d}-{p.name}"
        if not link.exists():
            os.symlink(p.resolve(), link)
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, type=Path)
    ap.add_argument("--clips", type=Path)
    ap.add_argument("--test", type=Path)
    ap.add_argument("--sizes", default="16,64,256,1000")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--preset", default="quick")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    work: Path = args.work
    source, test = args.clips, args.test
    if source is None:
        source, test = work / "toy-train", work / "toy-test"
        if not (source / "format.json").exists():
            write_toy_clips(source, max(sizes), size=64, seed=1)
            write_toy_clips(test, 200, size=64, seed=2)
    if test is None:
        raise SystemExit("--test is needed with --clips")
    config = AffordanceConfig.preset(args.preset).with_overrides({"train.steps": str(args.steps)})
    rows = []
    for n in sizes:
        run = work / f"G-{n}"
        trained = train(config, subset(source, n, work / f"clips-{n}"), run, log=lambda s: None)
        model, cfg = load(run)
        result = {"train_clips": n, "steps": args.steps, "train_precision": trained.precision["resolved"],
                  **evaluate(model, test, cfg)}
        print(json.dumps(result), flush=True)
        rows.append(result)
    print("| training clips | keypoint error | median | trajectory error | centre baseline |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['train_clips']} | {r['keypoint_error']:.4f} | {r['keypoint_error_median']:.4f} | "
              f"{r['trajectory_error']:.4f} | {r['baseline_keypoint_error_centre']:.4f} |")


if __name__ == "__main__":
    main()
