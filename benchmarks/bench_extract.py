"""Extraction speed given detections, at 456x256: frames per second per core (CPU time of one process).

Writes a toy EPIC-layout set (``swim.synthetic.epic``: ~3 s segments at 50 fps, JPEG frames, release-format
detections) once, then extracts it serially. Frames/s counts every frame of every annotated segment
(what `swim extract` covers), divided by the process CPU time, so the figure is per core and less
sensitive to other load on the machine than wall time (both are printed).

    PYTHONPATH=src python benchmarks/bench_extract.py [--segments 8] [--frames 150] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from swim.config import parse_overrides
from swim.extraction.extract import ExtractionConfig
from swim.extraction.pipeline import run_extraction
from swim.synthetic.epic import ToySegment, write_toy_epic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--segments", type=int, default=8)
    ap.add_argument("--frames", type=int, default=150, help="frames per segment (EPIC: ~3 s at 50 fps)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="ExtractionConfig override")
    ap.add_argument("--data", type=Path, help="reuse / keep the toy set here")
    args = ap.parse_args()
    data = args.data or Path(tempfile.mkdtemp(prefix="bench_extract_"))
    if not (data / "EPIC_100_train.csv").exists():
        segs = [ToySegment(frames=args.frames, contact_at=args.frames // 3, grasp=(k % 4 != 3)) for k in range(args.segments)]
        write_toy_epic(data, segs, seed=0)
    results = {}
    for name, extra in (("compensated", {}), ("uncompensated", {"compensate_camera": "false"})):
        cfg = ExtractionConfig().with_overrides({**parse_overrides(args.set), **extra})
        out = Path(tempfile.mkdtemp(prefix="bench_clips_"))
        shutil.rmtree(out)
        c0, w0 = time.process_time(), time.perf_counter()
        s = run_extraction(data, out, cfg)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        shutil.rmtree(out)
        results[name] = {
            "frames": s["frames"], "clips": s["clips"], "kept": s["kept"],
            "cpu_s": round(cpu, 3), "wall_s": round(wall, 3),
            "frames_per_cpu_second": round(s["frames"] / cpu, 1), "frames_per_wall_second": round(s["frames"] / wall, 1),
        }
    if args.data is None:
        shutil.rmtree(data)
    print(json.dumps({"image_size": [456, 256], **results}, indent=2))


if __name__ == "__main__":
    main()
