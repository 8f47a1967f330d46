"""``swim run``: the whole paper on the built-in simulated benchmark (:mod:`swim.eval.benchmark`), once or per seed."""

from __future__ import annotations

import argparse

from swim.cli.common import add_config_args, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="human videos -> G, W -> robot data -> fine-tune -> deploy -> continual -> report")
    p.add_argument("--out", default="runs/swim", help="output folder (rerun the same command to resume); default runs/swim")
    p.add_argument("--seeds", metavar="S,S,...",
                   help="run once per seed in OUT/seed-S and report their pooled success and spread in OUT/report, "
                        "e.g. --seeds 0,1,2 (instead of --set seed=S)")
    p.add_argument("--table1", action="store_true",
                   help="run every agent of the paper's Table 1 (SWIM and -single, MBRL-Affordance single and joint, "
                        "MBRL-single, MBRL-Pix-single, BC-Affordance, BC-Pix); the table goes to OUT/report/table1.md")
    from swim.eval.run_config import RunConfig

    add_config_args(p, default_preset="quick", presets=RunConfig.preset_names())
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from swim.errors import UserError
    from swim.eval.benchmark import run
    from swim.eval.run_config import RunConfig
    from swim.eval.seeds import run_seeds

    cfg = config_from_args(RunConfig, args)  # RunConfig.preset also sets its parts' preset fields
    if args.table1:
        from swim.agents.kinds import AGENTS

        if any(s.partition("=")[0].strip() == "agents" for s in args.set):
            raise UserError("give either --table1 (every agent) or --set agents=..., not both")
        cfg = cfg.with_overrides({"agents": ",".join(AGENTS)})
    if args.seeds is None:
        run(cfg, args.out)  # ends by printing the success table and the report's path
    else:
        if any(s.partition("=")[0].strip() == "seed" for s in args.set):
            raise UserError("give the seeds with --seeds only, not also --set seed=...")
        try:
            seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
        except ValueError:
            raise UserError(f"--seeds {args.seeds!r}: give integers separated by commas, e.g. --seeds 0,1,2") from None
        run_seeds(cfg, seeds, args.out)
    return 0
