"""Simulator blow-ups per 1000 collection episodes: G's collection (with the learned detector's crop, as ``swim run``
collects) in fresh worlds of each task, counting the episodes that ended unstable (``info["unstable"]``,
:meth:`swim.sim.world.World.instability`) and naming their worlds, so a fix to the model can be measured before and after.

    MUJOCO_GL=egl PYTHONPATH=src python benchmarks/blowups.py --stages RUN/seed-0/stages --tasks knife \\
        --episodes 1000 --work /tmp/blowups

G and the detector come from a finished ``swim run``'s stages (``affordance``, ``detector``). Worlds start at 700000
(no run collects, practises or evaluates there; ``--first-world`` moves them). A rerun resumes each task's episodes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from swim.affordance import load
from swim.agents.policy import collect_episodes
from swim.agents.swim_agent import AgentConfig
from swim.data.episodes import EpisodeDataset
from swim.detection.learned import LearnedDetector
from swim.sim.rollout import make_policy

FIRST_WORLD = 700_000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stages", type=Path, required=True, help="a finished run's stages folder (affordance, detector)")
    ap.add_argument("--tasks", default="knife")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--first-world", type=int, default=FIRST_WORLD, help="the first world's seed (default: %(default)s)")
    args = ap.parse_args()
    config = json.loads((args.stages.parent / "config.json").read_text())
    region = AgentConfig.from_dict(config["agent"]).region
    detector = LearnedDetector.load(args.stages / "detector")
    policy = make_policy("affordance", region=region, affordance=load(args.stages / "affordance"))
    result = {}
    for task in args.tasks.split(","):
        out = args.work / task
        start = time.perf_counter()
        collect_episodes(task, policy, args.episodes, out, seed=args.first_world, image_size=config["image_size"], detector=detector)
        data = EpisodeDataset(out)
        metas = [data.meta(i) for i in range(args.episodes)]
        unstable = [(m["seed"], m["info"]["unstable"]) for m in metas if m["info"].get("unstable")]
        result[task] = {"episodes": args.episodes, "unstable": len(unstable), "per_1000": 1000 * len(unstable) / args.episodes,
                        "worlds": unstable, "seconds": time.perf_counter() - start}
        print(task, json.dumps(result[task]))
    (args.work / "blowups.json").write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
