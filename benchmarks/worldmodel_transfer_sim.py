"""Does pre-training W on (synthetic) human videos speed up fine-tuning on simulated robot episodes?

The paper's Fig. "reconstruction in early training" on the project's own data: human videos from
``swim humanvideo generate``, affordance clips from ``swim extract``, robot episodes from ``swim collect``
in the simulator. It pre-trains W on the clips, fine-tunes on one robot's tasks jointly from the
pre-trained weights (SWIM) and from scratch (MBRL-Affordance) with the same settings and seeds, and
reports the steps each needs to reach given reconstruction-loss levels (trailing mean) and their ratio.

Every stage is the ``swim`` CLI run as a subprocess (the commands are printed and stored in
``WORK/transfer_sim.json``); each of them resumes, so rerunning this script skips finished work.

    PYTHONPATH=src python benchmarks/worldmodel_transfer_sim.py --work /tmp/transfer --clips 150 \\
        --tasks cabinet,veggies,knife --pretrain-steps 600 --finetune-steps 300 --seeds 0,1
    PYTHONPATH=src python benchmarks/worldmodel_transfer_sim.py --work /tmp/transfer ... --analyze-only
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from swim.training.metrics import read_metrics

CURVE_KEYS = ("train/loss/image", "train/loss/kl", "train/kl_raw", "train/image_mse")


def trailing_mean(values: list[float], window: int) -> list[float]:
    """Mean of each value with the ``window - 1`` before it (fewer at the start)."""
    return [float(np.mean(values[max(0, i - window + 1) : i + 1])) for i in range(len(values))]


def steps_to_reach(steps: list[int], values: list[float], level: float, window: int) -> int | None:
    """First logged step whose trailing mean (over ``window`` logged points) is <= ``level``; None if never."""
    for step, value in zip(steps, trailing_mean(values, window)):
        if value <= level:
            return step
    return None


def curve(run: Path) -> dict[str, list[float]]:
    """The logged metrics of a training output folder as columns: ``step`` and the CURVE_KEYS."""
    lines = read_metrics(run)
    if not lines:
        raise FileNotFoundError(f"{run}/metrics.jsonl: no metrics; run the training first (drop --analyze-only)")
    return {"step": [int(m["step"]) for m in lines], **{k: [float(m[k]) for m in lines] for k in CURVE_KEYS}}


class Runner:
    """Runs ``python -m swim ...`` stages, printing and recording each command and its wall time."""

    def __init__(self, log: list[dict], dry: bool) -> None:
        self.log = log
        self.dry = dry

    def swim(self, name: str, args: list[str]) -> None:
        cmd = [sys.executable, "-m", "swim", *args]
        shown = "swim " + " ".join(shlex.quote(a) for a in args)
        print(f"[{time.strftime('%H:%M:%S')}] {shown}", flush=True)
        if self.dry:
            return
        start = time.time()
        cpu0 = os.times()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        cpu1 = os.times()
        self.log.append({"stage": name, "command": shown, "wall_s": round(time.time() - start, 1),
                         "child_cpu_s": round((cpu1.children_user + cpu1.children_system)
                                              - (cpu0.children_user + cpu0.children_system), 1)})
        print(f"    {self.log[-1]['wall_s']} s wall, {self.log[-1]['child_cpu_s']} s CPU", flush=True)


def run_pipeline(a: argparse.Namespace, work: Path, tasks: list[str], seeds: list[int], log: list[dict]) -> None:
    prefix = a.name
    r = Runner(log, a.analyze_only)
    r.swim("generate", ["humanvideo", "generate", "--out", str(work / "hv"), "--clips", str(a.clips), "--seed", "0",
                        "--preset", "quick", "--workers", str(a.workers)])
    r.swim("extract", ["extract", "--epic", str(work / "hv"), "--out", str(work / "clips"), "--workers", str(a.workers)])
    for task in tasks:
        r.swim(f"collect {task}", ["collect", "--task", task, "--policy", a.policy, "--episodes", str(a.episodes),
                                   "--out", str(work / f"rd_{task}")])
    sets = [x for s in a.set for x in ("--set", s)]
    log_every = ["--set", f"train.log_every={a.log_every}"]

    def schedule(steps: int) -> list[str]:
        # one checkpoint (and picture) per `checkpoint_steps` batches; the total is what matters
        per = min(steps, a.checkpoint_steps)
        return ["--set", f"train.batches_per_iteration={per}", "--set", f"train.iterations={steps // per}"]

    r.swim("pretrain", ["worldmodel", "pretrain", "--clips", str(work / "clips"), "--out", str(work / "pretrain"),
                        "--preset", "quick", *schedule(a.pretrain_steps), *log_every, *sets])
    episodes = [str(work / f"rd_{t}") for t in tasks]
    for seed in seeds:
        for name, init in (("pretrained", ["--init", str(work / "pretrain")]), ("scratch", [])):
            r.swim(f"finetune {name} seed {seed}",
                   ["worldmodel", "finetune", "--episodes", *episodes, *init, "--out", str(work / f"{prefix}_{name}_s{seed}"),
                    "--preset", "quick", *schedule(a.finetune_steps), *log_every, "--set", f"train.seed={seed}", *sets,
                    *[x for s in a.finetune_set for x in ("--set", s)]])


def analyse(work: Path, prefix: str, seeds: list[int], window: int, fractions: list[float]) -> dict:
    """Steps to reach the levels for every seed; levels lie between the scratch run's first and final loss."""
    pre = curve(work / "pretrain")
    out: dict = {"pretrain": {k: {"first": pre[k][0], "last": pre[k][-1],
                                  "first_trailing": trailing_mean(pre[k], window)[window - 1] if len(pre[k]) >= window else None,
                                  "last_trailing": trailing_mean(pre[k], window)[-1]} for k in CURVE_KEYS},
                 "window_points": window, "seeds": {}}
    for seed in seeds:
        ft = {name: curve(work / f"{prefix}_{name}_s{seed}") for name in ("pretrained", "scratch")}
        scr, prt = ft["scratch"], ft["pretrained"]
        key = "train/loss/image"
        final = trailing_mean(scr[key], window)[-1]
        first = scr[key][0]
        levels = []
        for frac in fractions:
            level = final + frac * (first - final)
            s_pre = steps_to_reach(prt["step"], prt[key], level, window)
            s_scr = steps_to_reach(scr["step"], scr[key], level, window)
            levels.append({"fraction_of_scratch_range": frac, "level": round(level, 2), "pretrained_steps": s_pre,
                           "scratch_steps": s_scr,
                           "ratio_scratch_over_pretrained": round(s_scr / s_pre, 2) if s_pre and s_scr else None})
        out["seeds"][str(seed)] = {
            "levels": levels,
            "first_logged": {"pretrained": prt[key][0], "scratch": first},
            "final_trailing": {"pretrained": trailing_mean(prt[key], window)[-1], "scratch": final},
            "final_mse": {"pretrained": trailing_mean(prt["train/image_mse"], window)[-1],
                          "scratch": trailing_mean(scr["train/image_mse"], window)[-1]},
            "steps": scr["step"][-1],
        }
    return out


def plot(work: Path, prefix: str, seeds: list[int], window: int, result: dict, png: Path) -> None:
    from swim.eval.report import _pyplot

    plt = _pyplot()
    pre = curve(work / "pretrain")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    axes[0].plot(pre["step"], pre["train/loss/image"], color="C0", alpha=0.35)
    axes[0].plot(pre["step"], trailing_mean(pre["train/loss/image"], window), color="C0", label="image NLL")
    total = [i + k for i, k in zip(pre["train/loss/image"], pre["train/loss/kl"])]
    axes[0].plot(pre["step"], trailing_mean(total, window), color="C4", label="image + KL term")
    axes[0].set_title("pre-training on human clips")
    axes[0].legend()
    axes[0].set_ylabel("image loss (per frame, summed over pixels)")
    axes[1].plot(pre["step"], pre["train/kl_raw"], color="C1", label="KL before free nats")
    axes[1].plot(pre["step"], pre["train/loss/kl"], color="C2", ls="--", label="KL term (free nats 1.0; equal above 1)")
    axes[1].set_title("pre-training: KL")
    axes[1].legend()
    for seed, ls in zip(seeds, ("-", "--", ":", "-.")):
        for name, colour, label in (("pretrained", "C3", "from pre-trained (SWIM)"),
                                    ("scratch", "C7", "from scratch (MBRL-Affordance)")):
            c = curve(work / f"{prefix}_{name}_s{seed}")
            axes[2].plot(c["step"], trailing_mean(c["train/loss/image"], window), ls, color=colour,
                         label=f"{label}, seed {seed}")
        for lv in result["seeds"][str(seed)]["levels"]:
            axes[2].axhline(lv["level"], color="k", lw=0.5, ls=ls, alpha=0.4)
    axes[2].set_title(f"fine-tuning on robot episodes (trailing mean of {window} logs)")
    axes[2].set_ylabel("image loss; grey lines: the levels")
    axes[2].legend(fontsize=8)
    axes[2].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("step (batch)")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)


def early_pictures(work: Path, prefix: str, seed: int, step: int, png: Path) -> bool:
    """The two fine-tuning runs' reconstruction grids at ``step`` side by side (pre-trained left); False if absent."""
    from PIL import Image

    paths = [work / f"{prefix}_{name}_s{seed}" / "pictures" / f"step_{step:08d}.png" for name in ("pretrained", "scratch")]
    if not all(p.exists() for p in paths):
        return False
    left, right = (np.asarray(Image.open(p).convert("RGB")) for p in paths)
    gap = np.full((left.shape[0], 12, 3), 255, np.uint8)
    Image.fromarray(np.concatenate([left, gap, right], axis=1)).save(png)
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="/tmp/transfer", help="folder for data and runs (resumable)")
    ap.add_argument("--clips", type=int, default=150, help="human-video segments to generate")
    ap.add_argument("--episodes", type=int, default=25, help="robot episodes per task")
    ap.add_argument("--tasks", default="cabinet,veggies,knife", help="tasks fine-tuned on jointly (one robot)")
    ap.add_argument("--policy", default="random", help="collection policy (swim collect --policy)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--pretrain-steps", type=int, default=600)
    ap.add_argument("--finetune-steps", type=int, default=300)
    ap.add_argument("--checkpoint-steps", type=int, default=100, help="batches per iteration (checkpoint spacing)")
    ap.add_argument("--log-every", type=int, default=5)
    ap.add_argument("--window", type=int, default=4, help="logged points in the trailing mean")
    ap.add_argument("--fractions", default="0.5,0.25,0.1,0", help="levels: scratch final + f * (scratch first - final)")
    ap.add_argument("--seeds", default="0", help="fine-tuning seeds, e.g. 0,1")
    ap.add_argument("--set", action="append", default=[], help="world-model config override for every W run")
    ap.add_argument("--finetune-set", action="append", default=[], help="override for the fine-tuning runs only "
                    "(e.g. train.seq_len=3 for the Stretch)")
    ap.add_argument("--name", default="ft", help="prefix of the fine-tuning runs and of the record (several robots)")
    ap.add_argument("--analyze-only", action="store_true", help="print the commands, analyse the existing runs")
    ap.add_argument("--png", default=None, help="figure (default WORK/transfer_sim.png)")
    ap.add_argument("--picture-step", type=int, default=100, help="fine-tuning step of the reconstruction comparison")
    a = ap.parse_args()
    os.environ.setdefault("SWIM_PROGRESS", "0")
    work = Path(a.work)
    tasks = a.tasks.split(",")
    seeds = [int(s) for s in a.seeds.split(",")]
    record_path = work / f"{a.name}_transfer_sim.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else {}
    log: list[dict] = record.get("stages", [])  # every run appends (a resumed stage shows its short rerun)
    try:
        run_pipeline(a, work, tasks, seeds, log)
    finally:
        record["stages"] = log
        work.mkdir(parents=True, exist_ok=True)
        record_path.write_text(json.dumps(record, indent=2))
    result = analyse(work, a.name, seeds, a.window, [float(f) for f in a.fractions.split(",")])
    cfg = json.loads((work / "pretrain" / "checkpoint" / "config.json").read_text()) \
        if (work / "pretrain" / "checkpoint" / "config.json").exists() else None
    record.update({"args": vars(a), "result": result, "pretrain_config": cfg})
    record_path.write_text(json.dumps(record, indent=2))
    png = Path(a.png) if a.png else work / f"{a.name}_transfer_sim.png"
    plot(work, a.name, seeds, a.window, result, png)
    early_pictures(work, a.name, seeds[0], a.picture_step, png.with_name(png.stem + f"_recon_step{a.picture_step}.png"))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
