"""``swim run --estimate``: what a run will cost on this machine, stage by stage, before it starts.

The run's own code runs at the preset's sizes (batches, image sizes, models, proposals, tasks, agents, rounds) with
its amounts of work cut down: a few human clips, training steps, episodes and trials (:data:`PROBES`). Each stage's
time is taken as linear in every amount, ``t = a + sum_g b_g x_g``: a base probe runs every amount at its probe
size, then one probe per group (:data:`GROUPS`) doubles that group alone (a stage's training steps:
:func:`training_steps`), so ``b_g`` is the change in the stage's
time over the change in the group's amount, and the estimate is ``t_base + sum_g b_g (X_g - x_g)`` at the run's
amounts ``X``. A stage's time depends on more than its own amount (a fine-tuning stage loads every episode, a trial
plans over R_D), and each group's probe measures exactly that.

Peak memory (:class:`swim.machine.PeakMemory`, per stage) is extrapolated the same way from the changes above
:data:`MEMORY_NOISE`; below it they are taken as noise. Each probe runs in a fresh process (``swim run --config``), as
a run does: a probe after another in one process would find kernels warmed up and memory already held. The probes run in a temporary folder that is removed
afterwards: nothing of the run is written. A group whose probe would be the base (a preset already that small)
runs no probe of its own.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from swim.eval.run_config import RunConfig
from swim.eval.stages import StageError
from swim.machine import cpu_name, memory_bytes, usable_cores
from swim.progress import track
from swim.sim.tasks.base import TASKS

#: each group of amounts of work a run config sets, with their sizes in the base probe (doubled in the group's probe).
#: A W trains ``iterations x batches_per_iteration`` steps: its probes run one iteration of that many batches.
PROBES: dict[str, dict[str, int]] = {
    "human video": {"human_clips": 10},
    "training steps": {"affordance.train.steps": 8, "detector.train.steps": 20, "pretrain.train.batches_per_iteration": 8,
                       "finetune.batches_per_iteration": 8, "head.steps": 40},
    "robot episodes": {"episodes_per_task": 3},
    "trials": {"trials": 2},
}
GROUPS = tuple(PROBES)
#: set to 1 in every probe: the W's steps are in ``batches_per_iteration``
ONE_ITERATION = ("pretrain.train.iterations", "finetune.iterations", "continual_iterations")
#: the detector's renders follow its steps: probe renders = run renders x probe steps / run steps (at least 1)
RENDERS = ("detector.train.worlds_per_task", "detector.train.heldout_per_task")
#: changes of a stage's peak memory smaller than this (bytes) between probes are noise, not a trend
MEMORY_NOISE = 32 << 20
#: the part of a run's wall time outside its stages (results, report, pictures, agent folder), fitted as a stage
REST = "report, pictures, agent"


def get(config: Any, dotted: str) -> Any:
    """The value of a dotted field of a config (``affordance.train.steps``)."""
    for part in dotted.split("."):
        config = getattr(config, part)
    return config


def training_steps(stage: str, c: RunConfig) -> float | None:
    """The optimiser steps stage ``stage`` trains under ``c`` (None: it trains nothing)."""
    continual, rest = re.fullmatch(r"(round\d+-)?(.*)", stage).groups()
    if rest == "affordance":
        return c.affordance.train.steps
    if rest == "detector":
        return c.detector.train.steps
    if rest == "pretrain":
        return c.pretrain.train.iterations * c.pretrain.train.batches_per_iteration
    if "-head-" in rest:
        return c.head.steps
    if rest.startswith(("finetune-", "mbrl-")):
        joint = rest.rsplit("-", 1)[1] in {TASKS[t].robot_name for t in c.tasks}
        iterations = c.continual_iterations if continual else c.joint_iterations() if joint else c.finetune.iterations
        return iterations * c.finetune.batches_per_iteration
    return None


def amount(group: str, stage: str, c: RunConfig) -> float | None:
    """Group ``group``'s amount of work for ``stage`` under ``c`` (None: the stage has none of it)."""
    if group == "training steps":
        return training_steps(stage, c)
    (name,) = PROBES[group]
    return float(get(c, name))


def probe_config(config: RunConfig, doubled: str | None) -> RunConfig:
    """``config`` with every amount at its probe size (the group ``doubled`` at twice it), never above the run's
    own amount, each W one iteration long."""
    overrides: dict[str, str] = {name: "1" for name in ONE_ITERATION}
    for group in GROUPS:
        for name, size in PROBES[group].items():
            own = get(config, name) * (config.pretrain.train.iterations if name.startswith("pretrain.") else
                                       config.finetune.iterations if name.startswith("finetune.") else 1)
            overrides[name] = str(int(min(own, size * (2 if group == doubled else 1))))
    steps = int(overrides["detector.train.steps"])
    for name in RENDERS:
        overrides[name] = str(max(1, round(get(config, name) * steps / config.detector.train.steps)))
    return config.with_overrides(overrides)


@dataclass(frozen=True)
class StageCost:
    """One stage's estimate: ``seconds`` and ``peak_memory`` (bytes) at the run's amounts."""

    name: str
    seconds: float
    peak_memory: int


@dataclass(frozen=True)
class Estimate:
    """A run's estimate: its stages (the last, :data:`REST`, the time outside them), the probes' own time."""

    preset: str
    stages: list[StageCost]
    probe_seconds: float
    machine_memory: int
    seeds: int = 1

    @property
    def seconds(self) -> float:
        """The whole run (every seed)."""
        return self.seeds * sum(s.seconds for s in self.stages)

    @property
    def peak_memory(self) -> int:
        return max((s.peak_memory for s in self.stages), default=0)

    def too_big(self) -> list[StageCost]:
        """Stages whose peak memory exceeds the machine's."""
        return [s for s in self.stages if self.machine_memory and s.peak_memory > self.machine_memory]


def _probe(config: RunConfig, folder: Path) -> dict[str, Any]:
    """Run ``config`` in ``folder``, in a process of its own as a real run starts (so no probe inherits another's
    warmed-up kernels or memory); each stage's seconds (in the order the stages ran, then :data:`REST`: the rest of
    the process's wall time, its start included) and peak memory."""
    folder.mkdir(parents=True, exist_ok=True)
    config.save(folder.with_suffix(".json"))
    command = [sys.executable, "-m", "swim", "run", "--config", str(folder.with_suffix(".json")), "--out", str(folder)]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-12:])
        raise StageError(f"swim run --estimate: the probe run `{' '.join(command)}` failed:\n{tail}")
    order = [line.removeprefix("[stage] ").removesuffix(": running") for line in done.stdout.splitlines()
             if line.startswith("[stage] ") and line.endswith(": running")]
    results = json.loads((folder / "report" / "results.json").read_text())
    seconds = {k: results["timings"][k] for k in order}
    return {"seconds": {**seconds, REST: max(0.0, wall - sum(seconds.values()))}, "memory": results.get("peak_memory", {})}


def fit(config: RunConfig, probes: Mapping[str | None, Mapping[str, Any]], configs: Mapping[str | None, RunConfig],
        preset: str, seeds: int = 1, probe_seconds: float = 0.0) -> Estimate:
    """The estimate at ``config``'s amounts from the probes (``probes[None]`` the base, ``probes[g]`` group g's, each
    made with ``configs[...]``): ``t_base + sum_g (t_g - t_base) (X_g - x_g) / (x'_g - x_g)``, at least ``t_base``."""
    base = probes[None]
    stages = []
    for name, t0 in base["seconds"].items():
        m0 = float(base["memory"].get(name, 0))
        seconds, memory = float(t0), m0
        for group in GROUPS:
            x0, xg, full = (amount(group, name, configs[None]), amount(group, name, configs[group]),
                            amount(group, name, config))
            if x0 is None or xg is None or full is None or xg == x0:
                continue  # the stage has none of this work, or the run's amount is the probe's
            scale = (full - x0) / (xg - x0)
            # a change below zero is kept: clamping each group's change at zero would turn the probes' noise into a
            # bias upwards in every stage, through the groups it does not depend on
            seconds += (float(probes[group]["seconds"].get(name, t0)) - t0) * scale
            dm = float(probes[group]["memory"].get(name, m0)) - m0
            if dm > MEMORY_NOISE:
                memory += dm * scale
        stages.append(StageCost(name, max(seconds, float(t0)), int(memory)))  # never less than its probe took
    return Estimate(preset, stages, probe_seconds, memory_bytes(), seeds)


def estimate(config: RunConfig, preset: str, seeds: int = 1, log: Callable[[str], None] = print) -> Estimate:
    """Probe ``config`` on this machine (:func:`probe_config`: the base run, and one run per group whose probe
    differs from the base, in a temporary folder removed afterwards) and return the estimate of ``seeds``
    runs of it."""
    configs: dict[str | None, RunConfig] = {None: probe_config(config, None)}
    configs.update({g: probe_config(config, g) for g in GROUPS})
    runs = [None] + [g for g in GROUPS if configs[g] != configs[None]]  # a group already at the run's amount needs none
    log(f"estimate: {len(runs)} probe runs of {preset} at its sizes, a few steps of each stage")
    start = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix="swim-estimate-"))
    try:
        probes = {key: _probe(configs[key], root / ("base" if key is None else key.replace(" ", "-")))
                  for key in track(runs, "estimate: probe runs")}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    probes.update({g: probes[None] for g in GROUPS if g not in probes})
    return fit(config, probes, configs, preset, seeds, time.perf_counter() - start)


def describe(e: Estimate) -> str:
    """The estimate as the terminal table ``swim run --estimate`` prints."""
    gib = 2**30
    width = max([len(s.name) for s in e.stages] + [20])
    lines = [f"estimate of `swim run --preset {e.preset}`{f' x {e.seeds} seeds' if e.seeds > 1 else ''} on "
             f"{cpu_name()}, {usable_cores()} cores, {e.machine_memory / gib:.0f} GiB (probes took {e.probe_seconds:.0f} s)",
             f"{'stage':<{width}}  {'time':>9}  {'peak memory':>11}"]
    for s in e.stages:
        flag = "  WILL NOT FIT" if s in e.too_big() else ""
        memory = f"{s.peak_memory / gib:>7.2f} GiB" if s.name != REST else ""
        lines.append(f"{s.name:<{width}}  {_duration(s.seconds):>9}  {memory}{flag}".rstrip())
    lines.append(f"{'total':<{width}}  {_duration(e.seconds):>9}  {e.peak_memory / gib:>7.2f} GiB at most")
    big = e.too_big()
    lines.append(f"will not fit in {e.machine_memory / gib:.0f} GiB: {', '.join(s.name for s in big)}" if big
                 else "every stage fits in this machine's memory")
    return "\n".join(lines)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"

