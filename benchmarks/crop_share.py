"""How large G's crop is and how much of it the part to move fills, per region setting, in a run's collection worlds.

    PYTHONPATH=src python benchmarks/crop_share.py --run runs/medium/seed-0 --worlds 10

For each task, in the first ``--worlds`` worlds of the run's pix collection (``collect-pix-<task>``, else G's
``collect-<task>``), the crop :func:`swim.agents.region.task_region` gives at the first frame towards the goal image
with the run's learned detector (``region.part = goal``, the default) and with the simulator-truth stand-in
(``part = object``, the privileged default until 2026-12-24, and ``part = goal``). Printed per task and setting:
the crop's side (a fraction of the image side) and the share of the crop's area inside the box of the part the
task moves (:func:`swim.sim.truth.part_boxes`). A diagnostic: it reads the simulator's truth to measure the crops;
nothing that acts does. A uniform pixel in the crop (the pix agents) lands on the part about that share of the time.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from swim.agents.perception import load_detector, robot_for
from swim.agents.region import Box, RegionConfig, task_region
from swim.data.episodes import EpisodeDataset
from swim.eval import stage_names as names
from swim.sim.truth import part_boxes

SETTINGS = {"learned, part = goal": RegionConfig(source="learned", part="goal"),
            "truth, part = object": RegionConfig(source="truth", part="object"),
            "truth, part = goal": RegionConfig(source="truth", part="goal")}


def overlap(a: Box, b: Box) -> float:
    """Area of the intersection of two normalised boxes."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def world_seeds(seed_dir: Path, task: str, n: int) -> tuple[list[int], float | None]:
    """The first ``n`` collection worlds of ``task`` and that collection's contact rate."""
    for stage in (names.collection(task, "pix"), names.collection(task, "affordance")):
        d = seed_dir / "stages" / stage
        if (d / "stage.json").exists():
            episodes = EpisodeDataset(d)
            seeds = [int(episodes[i].seed) for i in range(min(n, len(episodes)))]
            return seeds, json.loads((d / "stage.json").read_text())["summary"].get("contact_rate")
    raise SystemExit(f"{seed_dir}: no collect-pix-{task} or collect-{task} stage; run swim run first")


def crop_share(task: str, seeds: list[int], region: RegionConfig, detector: object, image_size: int) -> tuple[float, float]:
    """Mean crop side and mean share of the crop inside the moving part's box over ``seeds``."""
    robot = robot_for(task, image_size, region, detector if region.source == "learned" else None)
    sides, shares = [], []
    with robot:
        for s in seeds:
            obs = robot.reset(s)
            crop = task_region(obs, robot.goal_image(), region)
            part = part_boxes(robot.env.world)[0]
            side = crop[2] - crop[0]
            sides.append(side)
            shares.append(overlap(crop, part) / side ** 2)
    return float(np.mean(sides)), float(np.mean(shares))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a seed folder of a finished swim run (DIR/seed-S)")
    ap.add_argument("--worlds", type=int, default=10, help="collection worlds per task")
    ap.add_argument("--tasks", nargs="+", help="default: the run's tasks")
    args = ap.parse_args()
    config = json.loads((args.run / "config.json").read_text())
    detector = load_detector("learned", args.run / "stages" / "detector" / "checkpoint")
    print("| task | setting | crop side | share of the crop on the part | collection's contact rate |\n|---|---|---|---|---|")
    for task in args.tasks or config["tasks"]:
        seeds, contact = world_seeds(args.run, task, args.worlds)
        for name, region in SETTINGS.items():
            side, share = crop_share(task, seeds, region, detector, int(config["image_size"]))
            shown = f"{contact:.2f}" if contact is not None and name.startswith("learned") else ""
            print(f"| {task} | {name} | {side:.2f} | {share:.2f} | {shown} |", flush=True)


if __name__ == "__main__":
    main()
