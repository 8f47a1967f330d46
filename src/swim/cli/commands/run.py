"""``swim run``: the whole paper on the built-in simulated benchmark (:mod:`swim.eval.benchmark`)."""

from __future__ import annotations

import argparse

from swim.cli.common import add_config_args, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="human videos -> G, W -> robot data -> fine-tune -> deploy -> continual -> report")
    p.add_argument("--out", default="runs/swim", help="output folder (rerun the same command to resume); default runs/swim")
    add_config_args(p, default_preset="quick")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from swim.eval.benchmark import Pipeline, RunConfig

    cfg = config_from_args(RunConfig, args)  # RunConfig.preset also sets its parts' preset fields
    page = Pipeline(cfg, args.out).run()
    print(f"report: {page}")
    return 0
