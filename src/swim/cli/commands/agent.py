"""``swim agent export | show``: a trained agent as one folder to move to the robot's computer (:mod:`swim.agent`)."""

from __future__ import annotations

import argparse

from swim.cli.common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    from swim.eval.export import EXPORTABLE

    parser = subparsers.add_parser("agent", help="a trained agent as one folder: export it from a run, show what it holds")
    sub = parser.add_subparsers(dest="agent_command", metavar="ACTION", required=True)

    p = sub.add_parser("export", help="pack G, W, R_D, the detector and the config of a finished run's agent into one "
                                      "folder (safetensors and JSON, with a sha256 manifest)")
    p.add_argument("--run", required=True, help="a finished `swim run` folder (one seed's: OUT/seed-S of a --seeds run)")
    p.add_argument("--out", required=True, help="the agent folder to write (must not exist)")
    p.add_argument("--agent", default="swim", choices=EXPORTABLE, help="which of the run's agents (default swim)")
    p.add_argument("--round", type=int, help="the continual round whose W's and R_D to pack (default: the last)")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_export)

    p = sub.add_parser("show", help="check an agent folder against its manifest and print its model card")
    p.add_argument("path", help="the agent folder")
    p.add_argument("--json", action="store_true", help="print agent.json's parts instead of the card")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_show)


def _export(args: argparse.Namespace) -> int:
    from swim.agent import load
    from swim.eval.export import export_agent

    out = export_agent(args.run, args.out, agent=args.agent, round_=args.round)
    trained = load(out)
    print(f"agent folder {out}: {trained.kind}, round {trained.source['round']}, tasks {', '.join(trained.tasks)}; "
          f"deploy with `swim deploy --agent-dir {out} --task TASK`")
    return 0


def _show(args: argparse.Namespace) -> int:
    from swim.agent import load

    trained = load(args.path)
    if args.json:
        print_json({"agent": trained.kind, "image_size": trained.image_size, "source": trained.source,
                    "tasks": {t: {"robot": p.robot, "world_model": str(p.world_model), "episodes": str(p.episodes)}
                              for t, p in trained.tasks.items()}})
    else:
        print(trained.card)
    return 0
