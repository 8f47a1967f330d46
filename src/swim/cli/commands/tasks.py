"""``swim tasks``: the simulated tasks, their robot and what success means."""

from __future__ import annotations

import argparse

from swim.cli.common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tasks", help="list the simulated tasks with their robot and description")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from swim.sim.tasks.base import get_task, task_names

    rows = [{"task": n, "robot": get_task(n).robot_name, "description": get_task(n).description} for n in task_names()]
    if args.json:
        print_json(rows)
        return 0
    width = max(len(r["task"]) for r in rows)
    for r in rows:
        print(f"{r['task']:<{width}}  {r['robot']:<8} {r['description']}")
    return 0
