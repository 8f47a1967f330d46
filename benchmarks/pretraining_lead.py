"""How long human-video pre-training keeps W ahead during fine-tuning: W fine-tuned on one size of a robot-data curve
(``swim run --robot-episodes``), from the pre-trained W and from scratch, with W's held-out prediction
(:func:`swim.worldmodel.evaluate.heldout_metrics`) measured after every iteration, on the episodes the curve holds
out (the largest size's BC-Affordance trials).

    MUJOCO_GL=egl PYTHONPATH=src python benchmarks/pretraining_lead.py --curve runs/curve --size 10 --seed 0 \\
        --iterations 12 --work /tmp/lead

Each robot's joint W trains as the curve's did (its config, the same episodes and labels, the same seed), one
iteration at a time: every call resumes the one before, so the run is the uninterrupted one's. The JSON
(``WORK/lead.json``) holds the error per iteration; the figure ``WORK/lead.png`` draws it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from swim.agents.rewards import load_labels, reward_fn
from swim.config import parse_overrides
from swim.eval import stage_names as names
from swim.eval.curve import heldout_source, size_folder
from swim.eval.plotting import pyplot, save_figure
from swim.eval.run_config import RunConfig, robots_of
from swim.worldmodel.data import EpisodeSequences
from swim.worldmodel.evaluate import heldout_metrics
from swim.worldmodel.train import load, train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--curve", type=Path, required=True, help="a finished `swim run --robot-episodes` folder")
    ap.add_argument("--size", type=int, required=True, help="robot episodes a task: which size's data to fine-tune on")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--heldout-size", type=int,
                    help="whose BC-Affordance trials are the held-out episodes (default: the curve's largest size so far)")
    ap.add_argument("--robots", help="comma-separated robots (default: every robot of the run)")
    ap.add_argument("--inits", default="pretrained,scratch", help="which starts: pretrained, scratch or both")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="overrides of the run's config for this fine-tuning, e.g. finetune.kl_scale=3")
    ap.add_argument("--work", type=Path, required=True)
    args = ap.parse_args()
    sizes = sorted(int(p.name.split("-")[1]) for p in args.curve.glob("episodes-*"))
    heldout_size = args.heldout_size or sizes[-1]
    run = args.curve / size_folder(args.size) / f"seed-{args.seed}"
    stages, last = run / "stages", args.curve / size_folder(heldout_size) / f"seed-{args.seed}" / "stages"
    cfg = RunConfig.load(run / "config.json").with_overrides(parse_overrides(args.set)).seeded()
    heldout_agent = heldout_source(cfg)
    result: dict = {"size": args.size, "seed": args.seed, "iterations": args.iterations, "heldout_size": heldout_size,
                    "batches_per_iteration": cfg.finetune.batches_per_iteration, "set": args.set, "robots": {}}
    for robot, tasks in robots_of(cfg.tasks).items():
        if args.robots and robot not in args.robots.split(","):
            continue
        roots = [stages / names.collection(t, "affordance") for t in tasks]
        rewards = [r for t, root in zip(tasks, roots) for r in load_labels(stages / names.labels(Path(root.name)), [root])]
        job = cfg.finetune_job()
        source = EpisodeSequences([str(r) for r in roots], job.model.image_size, job.train.seq_len, reward_fn(rewards))
        heldout = EpisodeSequences([str(last / names.deploy(heldout_agent, t) / "episodes") for t in tasks],
                                   job.model.image_size, job.train.seq_len)
        per_init = {}
        for init in args.inits.split(","):
            out = args.work / f"{robot}-{init}"
            start = stages / names.PRETRAIN if init == "pretrained" else None
            rows = []
            for k in range(1, args.iterations + 1):
                model = train(cfg.finetune_job(k).with_overrides({"train.pictures": "false"}), source, out, init=start).model
                rows.append({"iteration": k, **heldout_metrics(model.eval(), heldout)})
                print(robot, init, json.dumps(rows[-1]), flush=True)
            before = heldout_metrics(load(start)[0], heldout) if start is not None else None
            per_init[init] = {"before": before, "per_iteration": rows}
        result["robots"][robot] = per_init
    args.work.mkdir(parents=True, exist_ok=True)
    (args.work / "lead.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(result, args.work / "lead.png")


def plot(result: dict, path: Path) -> None:
    plt = pyplot()
    robots = list(result["robots"])
    fig, axes = plt.subplots(1, len(robots), figsize=(4 * len(robots), 3), dpi=100, squeeze=False)
    for ax, robot in zip(axes.flat, robots):
        for init, r in result["robots"][robot].items():
            steps = [row["iteration"] * result["batches_per_iteration"] for row in r["per_iteration"]]
            ax.plot(steps, [row["open_loop_mse"] for row in r["per_iteration"]], marker="o", ms=3, label=init)
        ax.set_title(f"{robot}: {result['size']} episodes a task, seed {result['seed']}", fontsize=9)
        ax.set_xlabel("fine-tuning steps")
    axes.flat[0].set_ylabel("held-out open-loop MSE")
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


if __name__ == "__main__":
    main()
