"""Flip random bytes of one episode or clip record and count what the reader does: refuse it (naming the file) or
load it anyway. A record loaded anyway is compared with the original: the same values (the flip hit a zip field no
reader uses, such as a timestamp) or changed values, which would be corruption used silently.

    PYTHONPATH=src python benchmarks/flip_scan.py RUN/stages/collect-knife/episode_000003.npz --flips 1500
    PYTHONPATH=src python benchmarks/flip_scan.py RUN/stages/clips/shard-00000/P01_01_0.npz --flips 1500
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import tempfile
from pathlib import Path

import numpy as np

from swim.data.clips import ClipDataset
from swim.data.episodes import EpisodeDataset
from swim.data.npz import DataFormatError


def same(x: object, y: object) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.array_equal(x, y)
    if hasattr(x, "__dict__"):
        return type(x) is type(y) and vars(x).keys() == vars(y).keys() and all(same(vars(x)[k], vars(y)[k]) for k in vars(x))
    return x == y


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("record", type=Path, help="an episode_*.npz or a clip's .npz, in its folder as swim wrote it")
    ap.add_argument("--flips", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    episode = args.record.name.startswith("episode_")
    work = Path(tempfile.mkdtemp())
    # a clip sits in a shard folder below its root's format.json; an episode beside its folder's
    root = args.record.parent if episode else args.record.parent.parent
    shutil.copy(root / "format.json", work)
    target = work / args.record.relative_to(root)
    target.parent.mkdir(parents=True, exist_ok=True)
    read = (lambda: EpisodeDataset(work)[0]) if episode else (lambda: ClipDataset(work)[0])
    data = args.record.read_bytes()
    target.write_bytes(data)
    original = read()
    counts = {"refused": 0, "same_values": 0, "changed_values": 0}
    for pos in random.Random(args.seed).sample(range(len(data)), min(args.flips, len(data))):
        damaged = bytearray(data)
        damaged[pos] ^= 0x10
        target.write_bytes(bytes(damaged))
        try:
            loaded = read()
        except DataFormatError:
            counts["refused"] += 1
            continue
        counts["same_values" if same(loaded, original) else "changed_values"] += 1
    shutil.rmtree(work)
    print(json.dumps({"record": str(args.record), "bytes": len(data), **counts}))


if __name__ == "__main__":
    main()
