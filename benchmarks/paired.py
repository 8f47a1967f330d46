"""Two agents' trials compared world by world: a sign test over the trial worlds both ran, per task, per robot, per
seed and pooled, from finished ``swim run`` folders.

    PYTHONPATH=src python benchmarks/paired.py --run runs/table1 --agents swim mbrl_affordance
    PYTHONPATH=src python benchmarks/paired.py --run runs/a --against runs/b --agents swim   # one agent, two runs

Every agent of a run (and every run of one preset) plays the same trial worlds, so where two agents' success rates
differ by a little, the worlds one wins and the other loses say whether it is more than chance: ``+gained
-lost`` and the two-sided sign test's p (:func:`swim.stats.sign_test`). ``--run`` is a run folder (``seed-S``
inside, as ``--seeds`` writes it) or one seed's folder. Reads each ``stages/deploy-<agent>-<task>/episodes``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable

from swim.data.episodes import EpisodeDataset
from swim.eval import stage_names as names
from swim.eval.funnel import seed_folders
from swim.eval.run_config import robots_of
from swim.stats import sign_test

Key = tuple[str, str, int]  # (seed folder, task, world seed)
Outcomes = dict[Key, bool]


def outcomes(run: Path, agent: str) -> Outcomes:
    """(seed folder, task, world seed) -> success of ``agent``'s round-0 trials in ``run``."""
    out: Outcomes = {}
    for folder in seed_folders(run):
        prefix = names.deploy(agent, "")
        for d in sorted((folder / "stages").glob(prefix + "*")):
            task = d.name[len(prefix):]
            if "-" in task or not (d / "stage.json").exists():  # another agent whose name extends this one's
                continue
            for e in EpisodeDataset(d / "episodes"):
                out[(folder.name, task, int(e.seed))] = bool(e.success)
    if not out:
        raise SystemExit(f"{run}: no finished deploy-{agent}-<task> stage; is {agent!r} one of the run's agents?")
    return out


def compare(a: Outcomes, b: Outcomes, keep: Callable[[Key], bool] = lambda key: True) -> str:
    """One line: both agents' rates over the worlds both ran that ``keep`` keeps, the worlds won and lost, the p."""
    keys = [k for k in a if k in b and keep(k)]
    if not keys:
        return "no shared trial worlds"
    gained = sum(a[k] and not b[k] for k in keys)
    lost = sum(b[k] and not a[k] for k in keys)
    return (f"{sum(a[k] for k in keys) / len(keys):.2f} against {sum(b[k] for k in keys) / len(keys):.2f}, "
            f"+{gained} -{lost}, p = {sign_test(gained, lost):.3f} ({len(keys)} worlds)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a finished swim run folder")
    ap.add_argument("--against", type=Path, help="a second run for the second agent (default: --run)")
    ap.add_argument("--agents", nargs="+", required=True, help="the first agent and the second (default: the first)")
    args = ap.parse_args()
    first, second = args.agents[0], args.agents[-1]
    a, b = outcomes(args.run, first), outcomes(args.against or args.run, second)
    print(f"{first} ({args.run}) against {second} ({args.against or args.run}), trial world by trial world")
    print(f"  every trial: {compare(a, b)}")
    tasks = sorted({k[1] for k in a})
    for robot, of_robot in robots_of(tasks).items():
        print(f"  {robot}: {compare(a, b, lambda k: k[1] in of_robot)}")
    for task in tasks:
        print(f"  {task}: {compare(a, b, lambda k: k[1] == task)}")
    for folder in sorted({k[0] for k in a}):
        print(f"  {folder}: {compare(a, b, lambda k: k[0] == folder)}")


if __name__ == "__main__":
    main()
