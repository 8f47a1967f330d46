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
    p.add_argument("--robot-episodes", metavar="N,N,...",
                   help="the robot-data curve: run at each number of robot episodes a task (e.g. 5,10,20,40) in "
                        "OUT/episodes-N, sharing the stages that do not depend on it, and draw success against it in "
                        "OUT/report (with --seeds: every size over those seeds)")
    p.add_argument("--table1", action="store_true",
                   help="run every agent of the paper's Table 1 (SWIM and -single, MBRL-Affordance single and joint, "
                        "MBRL-single, MBRL-Pix-single, BC-Affordance, BC-Pix); the table goes to OUT/report/table1.md")
    p.add_argument("--estimate", action="store_true",
                   help="print each stage's time and peak memory on this machine and what will not fit, from a few "
                        "steps of every stage at the preset's sizes (up to five short probe runs in a temporary folder); "
                        "writes no run")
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

        if _given(args, "agents"):
            raise UserError("give either --table1 (every agent) or --set agents=..., not both")
        cfg = cfg.with_overrides({"agents": ",".join(AGENTS)})
    if args.estimate:
        from swim.eval.estimate import describe, estimate

        if args.robot_episodes is not None:
            raise UserError("--estimate estimates one run (or --seeds runs); leave out --robot-episodes and estimate "
                            "each size with --set episodes_per_task=N")
        seeds = 1 if args.seeds is None else len(_seeds(args))
        print(describe(estimate(cfg, args.config or args.preset, seeds)))
        return 0
    if args.robot_episodes is not None:
        from swim.eval.curve import run_curve

        if _given(args, "episodes_per_task"):
            raise UserError("give the robot-data sizes with --robot-episodes only, not also --set episodes_per_task=...")
        seeds = [cfg.seed] if args.seeds is None else _seeds(args)
        page = run_curve(cfg, _integers(args.robot_episodes, "--robot-episodes", "5,10,20,40"), seeds, args.out)
        print(f"the robot-data curve: {page} (its tables: {page.parent / 'curve.md'})")
    elif args.seeds is None:
        run(cfg, args.out)  # ends by printing the success table and the report's path
    else:
        run_seeds(cfg, _seeds(args), args.out)
    return 0


def _given(args: argparse.Namespace, field: str) -> bool:
    return any(s.partition("=")[0].strip() == field for s in args.set)


def _seeds(args: argparse.Namespace) -> list[int]:
    from swim.errors import UserError

    if _given(args, "seed"):
        raise UserError("give the seeds with --seeds only, not also --set seed=...")
    return _integers(args.seeds, "--seeds", "0,1,2")


def _integers(text: str, flag: str, example: str) -> list[int]:
    from swim.errors import UserError

    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise UserError(f"{flag} {text!r}: give integers separated by commas, e.g. {flag} {example}") from None
