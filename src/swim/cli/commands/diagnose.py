"""``swim diagnose``: the success funnel of a finished ``swim run`` (where success is lost, per task and source)."""

from __future__ import annotations

import argparse
from pathlib import Path

from swim.cli.common import holding
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("diagnose", help="success funnel of a finished run: proposals executed in the trial worlds, W's ranking")
    p.add_argument("--run", required=True, help="a finished `swim run` folder (or a `--seeds` run: its seed-<s> folders are pooled)")
    p.add_argument("--task", default="all", help="task, comma-separated tasks, or all (the run's tasks)")
    p.add_argument("--trials", type=int, default=4, help="deployment worlds per task and seed (the run's first trials)")
    p.add_argument("--top", type=int, default=20, help="best-scored proposals executed per variant and trial")
    p.add_argument("--random", type=int, default=30, help="random proposals executed per source (GMM, G) and trial")
    p.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[,KEY=VALUE]",
                   help="an extra scoring variant: overrides of the run's agent config, e.g. "
                        "'no_gmm:planning.gmm_proposals=0' (repeatable; default and no_head are always measured)")
    p.add_argument("--base", action="append", default=[], metavar="KEY=VALUE",
                   help="override the run's agent config under every variant, e.g. planning.anchor_fraction=0.5 (repeatable)")
    p.add_argument("--agent", default="swim",
                   help="whose W scores the proposals: swim (default), swim_single, or mbrl_affordance[_single] (W from "
                        "scratch, for comparing W's ranking with and without human-video pre-training)")
    p.add_argument("--out", help="write the funnels as JSON here (default RUN/report/funnel.json)")
    p.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_diagnose)


def parse_variants(specs: list[str]) -> dict[str, dict[str, str]]:
    """``NAME:KEY=VALUE[,KEY=VALUE]`` strings -> {name: overrides}, after the default variants."""
    from swim.eval.funnel import DEFAULT_VARIANTS

    out = {k: dict(v) for k, v in DEFAULT_VARIANTS.items()}
    for spec in specs:
        name, sep, rest = spec.partition(":")
        pairs = [kv.partition("=") for kv in rest.split(",") if kv]
        if not sep or not name or not pairs or any(not k or not eq for k, eq, _ in pairs):
            raise UserError(f"--variant {spec!r}: expected NAME:KEY=VALUE[,KEY=VALUE], e.g. no_gmm:planning.gmm_proposals=0")
        if name in out:
            raise UserError(f"--variant {spec!r}: the name {name!r} is taken; choose another")
        out[name] = {k: v for k, _, v in pairs}
    return out


def _funnel_file(args: argparse.Namespace) -> Path:
    return Path(args.out) if args.out else Path(args.run) / "report" / "funnel.json"


@holding(_funnel_file, "swim diagnose")
def _diagnose(args: argparse.Namespace) -> int:
    import json

    from swim.cli.common import print_json
    from swim.config import parse_overrides
    from swim.atomic import atomic_write_text
    from swim.eval.run_config import RunConfig
    from swim.eval.funnel import FunnelConfig, pool, seed_folders, table, task_funnel

    config = FunnelConfig(trials=args.trials, top=args.top, random=args.random)
    variants = parse_variants(args.variant)
    folders = seed_folders(args.run)
    run_tasks = RunConfig.load(folders[0] / "config.json").tasks
    tasks = list(run_tasks) if args.task == "all" else [t.strip() for t in args.task.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in run_tasks]
    if unknown:
        raise UserError(f"--task {args.task}: {', '.join(unknown)} not among the run's tasks ({', '.join(run_tasks)})")
    base = parse_overrides(args.base)
    funnels = {t: [task_funnel(f, t, config, variants, base=base, agent=args.agent) for f in folders] for t in tasks}
    pooled = {t: pool(fs) for t, fs in funnels.items()}
    result = {"run": str(args.run), "seeds": [f.name for f in folders], "variants": variants, "config": config.to_dict(), "base": base,
              "pooled": pooled, "per_seed": funnels, "table": table(pooled, list(variants))}
    out = _funnel_file(args)
    atomic_write_text(out, json.dumps(result, indent=2, sort_keys=True, default=float) + "\n")
    if args.json:
        print_json(result)
    else:
        print(result["table"])
        print(f"funnel: {out}")
    return 0
