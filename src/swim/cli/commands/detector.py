"""``swim detector train | detect``: the detector that boxes the task's object for G's crop (docs/detection.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from swim.detection.base import Detections

from swim.cli.common import add_config_args, config_from_args, print_json, holding


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("detector", help="the object detector of G's crop: train it on simulator renders, run it")
    sub = parser.add_subparsers(dest="detector_command", metavar="ACTION", required=True)

    p = sub.add_parser("train", help="render labelled worlds no other stage uses, train the detector on them, and measure "
                                     "it on held-out worlds (reruns resume)")
    p.add_argument("--out", required=True, help="output directory (renders/, checkpoint/, metrics.jsonl, quality.json)")
    p.add_argument("--task", action="append", help="a task whose scene to render (repeatable; default all six)")
    p.add_argument("--json", action="store_true", help="print the held-out quality as JSON")
    add_config_args(p)
    p.set_defaults(func=_train)

    p = sub.add_parser("detect", help="boxes of named objects in an image or a simulated task's view, drawn in a PNG")
    p.add_argument("--detector", required=True, help="a trained detector folder (or OWLv2 weights with --open-vocab)")
    p.add_argument("--open-vocab", action="store_true", help="--detector holds OWLv2 / Grounding DINO weights")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--image", help="RGB image (PNG/JPEG)")
    src.add_argument("--task", help="a simulated task: its first view (world --seed) at the detector's input size")
    p.add_argument("--seed", type=int, default=100_000, help="world seed of --task")
    p.add_argument("--objects", help="comma-separated names to find (default: --task's objects)")
    p.add_argument("--out", help="PNG with the boxes drawn")
    p.add_argument("--crops", action="store_true",
                   help="with --task: also G's crop of each region.part (object, goal), drawn dashed on the view and "
                        "on the task's goal image beside it")
    p.add_argument("--image-size", type=int, default=64, help="with --crops: the models' image size the crops are "
                                                              "computed at (the run's image_size)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_detect)


def _train(args: argparse.Namespace) -> int:
    import json

    from swim.atomic import atomic_write_text
    from swim.detection.config import DetectorConfig
    from swim.eval.detector import make_detector
    from swim.sim.tasks.base import get_task, task_names

    config = config_from_args(DetectorConfig, args)
    tasks = tuple(args.task) if args.task else tuple(task_names())
    for t in tasks:
        get_task(t)
    summary = make_detector(config, tasks, args.out, log=print)
    atomic_write_text(Path(args.out) / "quality.json", json.dumps(summary["heldout"], indent=2) + "\n")
    if args.json:
        print_json(summary["heldout"])
    return 0


@holding(lambda a: a.out, "swim detector detect")
def _detect(args: argparse.Namespace) -> int:
    from swim.agents.perception import load_detector
    from swim.detection.pictures import draw_detections
    from swim.errors import UserError

    if args.crops and not args.task:
        raise UserError("--crops needs --task: G's crops are computed towards the task's goal image")
    detector = load_detector("open_vocab" if args.open_vocab else "learned", args.detector)
    if args.task:
        from swim.sim.tasks.base import get_task
        from swim.sim.world import World

        task = get_task(args.task)
        world = World(task, int(detector.input_size) or 256)
        try:
            world.reset(args.seed)
            rgb = world.camera_rgb(world.image_size)
        finally:
            world.close()
        names = tuple(n.strip() for n in args.objects.split(",")) if args.objects else task.objects
    else:
        from swim.video.frames import read_image

        rgb = read_image(args.image, "--image")
        if not args.objects:
            raise UserError("--image needs --objects NAME[,NAME]: what the detector should find")
        names = tuple(n.strip() for n in args.objects.split(","))
    det = detector.detect(rgb, names)
    rows = [{"name": n, "box": [round(float(x), 4) for x in b], "score": round(float(s), 4)}
            for n, b, s in zip(det.names, det.boxes, det.scores)]
    crops, goal = _crops(args, det) if args.crops else ({}, None)
    if args.out:
        draw_detections(rgb, det, args.out, scale=max(1, 384 // rgb.shape[0]), crops=crops,
                        goal=None if goal is None else _resized(goal, rgb.shape[0]))
    if args.json:
        print_json({"detections": rows, "crops": {k: [round(x, 4) for x in v] for k, v in crops.items()},
                    "out": args.out})
    else:
        for r in rows:
            print(f"{r['name']}: box {r['box']} score {r['score']}")
        for part, box in crops.items():
            print(f"G's crop, {part}: {[round(x, 4) for x in box]}")
        if args.out:
            print(f"drawn in {args.out}")
    return 0


def _crops(args: argparse.Namespace, det: Detections) -> tuple[dict[str, tuple[float, float, float, float]], np.ndarray]:
    """G's crop for each ``region.part`` from the detector's boxes ``det``, computed as collection and deployment do
    (the view and the goal image at the models' ``--image-size``), and that goal image."""
    import numpy as np

    from swim.agents.region import RegionConfig, task_region
    from swim.sim.env import render_goal
    from swim.sim.tasks.base import get_task
    from swim.sim.world import World

    task = get_task(args.task)
    world = World(task, args.image_size)
    try:
        world.reset(args.seed)
        view = world.observe()["rgb"]
    finally:
        world.close()
    goal = render_goal(task, args.seed, args.image_size)["rgb"]
    obs = {"rgb": view, "detection": np.asarray(det.boxes)}
    crops = {f"part = {part}": task_region(obs, goal, RegionConfig(part=part)) for part in ("object", "goal")}
    return {k: tuple(float(x) for x in v) for k, v in crops.items() if v is not None}, goal


def _resized(rgb: np.ndarray, size: int) -> np.ndarray:
    """(size, size, 3) uint8 nearest-neighbour resize of a square image, to draw beside the detector's view."""
    import numpy as np
    from PIL import Image

    return np.asarray(Image.fromarray(rgb).resize((size, size), Image.NEAREST))
