"""Generation speed of the synthetic human-video set, and where the time goes.

Renders ``--videos`` videos of ``--clips`` segments at the given preset and size, timing each stage of every
frame (simulation and scripting, RGB render, segmentation render, JPEG encode + write, detections) in one
process. Prints wall time and process CPU time per frame (CPU time includes Mesa llvmpipe's render threads;
on a loaded machine wall time is the noisier of the two), and clips per minute.

    PYTHONPATH=src python benchmarks/bench_humanvideo.py [--preset quick] [--size 456x256] [--videos 2] [--clips 5]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import cv2
import numpy as np

from swim.humanvideo.config import HumanVideoConfig
from swim.humanvideo.detector import NoisyDetector, SegmentationLabels
from swim.humanvideo.generate import VideoSpec, build_scene
from swim.humanvideo.motion import SegmentTruth, choose_targets, perform
from swim.humanvideo.scene import CAMERA
from swim.sim.rendering import Renderer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--size", default="456x256")
    ap.add_argument("--videos", type=int, default=2)
    ap.add_argument("--clips", type=int, default=5)
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    cfg = HumanVideoConfig.preset(args.preset).with_overrides({"width": str(w), "height": str(h)})
    wall, cpu = defaultdict(float), defaultdict(float)
    frames = 0

    def lap(name: str, t0: tuple[float, float]) -> tuple[float, float]:
        t1 = (time.perf_counter(), time.process_time())
        wall[name] += t1[0] - t0[0]
        cpu[name] += t1[1] - t0[1]
        return t1

    start = (time.perf_counter(), time.process_time())
    for i in range(args.videos):
        t = (time.perf_counter(), time.process_time())
        spec = VideoSpec(i, 0, i, tuple(range(args.clips)))
        scene, rng = build_scene(spec, cfg, 0)
        segs = [SegmentTruth(k, g, True) for k, g in enumerate(choose_targets(scene, rng, args.clips))]
        det = NoisyDetector(SegmentationLabels(scene), cfg.noise, scene.style.side, np.random.default_rng(i))
        rgb_r = Renderer(scene.model, h, w)
        seg_r = Renderer(scene.model, h // cfg.segmentation_scale, w // cfg.segmentation_scale)
        t = lap("setup (kitchen, compile, GL contexts)", t)
        it = perform(scene, rng, cfg, segs)
        while True:
            try:
                state = next(it)
            except StopIteration:
                break
            t = lap("simulate + script", t)
            img = rgb_r.rgb(scene.data, CAMERA)
            t = lap("render rgb", t)
            seg = seg_r.segmentation(scene.data, CAMERA)
            t = lap("render segmentation", t)
            ok, jpg = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
            jpg.tobytes()
            t = lap("jpeg encode", t)
            det.detect("P01_01", state, det.map.labels(seg))
            t = lap("detections", t)
            frames += 1
        rgb_r.close()
        seg_r.close()
    total_wall = time.perf_counter() - start[0]
    total_cpu = time.process_time() - start[1]
    clips = args.videos * args.clips
    print(json.dumps({
        "preset": args.preset, "size": args.size, "fps": cfg.fps, "frames": frames, "clips": clips,
        "ms_per_frame_wall": round(1e3 * total_wall / frames, 2), "ms_per_frame_cpu": round(1e3 * total_cpu / frames, 2),
        "clips_per_minute_wall": round(60 * clips / total_wall, 1),
        "stages_ms_per_frame_wall": {k: round(1e3 * v / frames, 2) for k, v in wall.items()},
        "stages_ms_per_frame_cpu": {k: round(1e3 * v / frames, 2) for k, v in cpu.items()},
    }, indent=2))


if __name__ == "__main__":
    main()
