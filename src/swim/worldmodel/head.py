"""Task reward heads: W's reward head refitted to one task's labelled episodes, the rest of W frozen.

A joint W's own head is trained with W on every task of its robot. It carries one task's rule over to another
that looks alike: the Stretch's joint head learns the dishwasher's "the handle goes down as the door opens" and
scores pushing the can's lid down as progress (docs/run-log.md). A planner of one task needs only that task's head, so
:func:`train` fits a fresh head (W's architecture, re-initialised) on W's posterior features of the task's own
episodes and their goal-distance labels, with the encoder and the dynamics unchanged, and writes a whole W
checkpoint in W's format (:func:`swim.worldmodel.train.load` reads it; the planner needs no other change).

Fitting takes seconds: the features are filtered once (episodes (T+1, S, S, 3) -> head inputs (T+1, F')), then
``steps`` minibatches of ``batch_size`` frames train the head alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch
from torch import Tensor, nn

from swim.config import Config
from swim.data.lock import claim
from swim.nn.precision import choice
from swim.training import checkpoint as ckpt
from swim.training.contract import CHECKPOINT, TrainingError, TrainResult
from swim.training.distributed import resolve_device
from swim.worldmodel import losses as L
from swim.worldmodel.data import EpisodeSequences
from swim.worldmodel.model import WorldModel
from swim.worldmodel.train import load

HEAD_CONFIG = "head.json"  # the HeadConfig beside the checkpoint: W's own config.json describes W


@dataclass(frozen=True)
class HeadConfig(Config):
    """How a task's reward head is fitted on a frozen W."""

    PRESETS: ClassVar = {"debug": {"steps": 20, "batch_size": 32}}

    steps: int = 1000  # Adam steps over minibatches of frames (300 and 3000 planned alike in the validation worlds)
    batch_size: int = 256  # frames per step, drawn with replacement from all of the task's frames
    lr: float = 3e-4
    seed: int = 0
    device: str = "auto"  # auto: CUDA where present, else CPU

    def validate(self) -> None:
        self.check(self.steps >= 1, "steps", "must be >= 1")
        self.check(self.batch_size >= 1, "batch_size", "must be >= 1")
        self.check(self.lr > 0, "lr", "must be > 0")


def head_inputs(model: WorldModel, source: EpisodeSequences) -> tuple[Tensor, Tensor]:
    """The head's inputs and targets over every labelled frame of ``source`` (whole episodes, posterior mean):
    inputs (N, cfg.reward_input_size) and labels (N,), on W's device."""
    if source.reward_fn is None:
        raise TrainingError("the task head needs reward labels: give the episodes a reward_fn (swim.agents.rewards)")
    xs, ys = [], []
    for i in range(len(source)):
        item = source.whole(i)
        if item.reward is None:
            continue
        if item.goal is None and model.cfg.reward_goal:
            raise TrainingError(f"{item.source}: no goal image beside its labels, and this W's head is goal-conditioned; "
                                "compute the labels with swim.agents.rewards.compute_labels")
        feats = model.observe(torch.from_numpy(item.frames)[None], torch.from_numpy(item.actions)[None]).feature[0]
        goal = None if item.goal is None else model.features(torch.from_numpy(item.goal).permute(2, 0, 1)[None])[0]
        keep = torch.from_numpy(item.reward_mask).to(feats.device)
        xs.append(model.reward_input(feats, goal)[keep])
        ys.append(torch.from_numpy(item.reward).to(feats.device)[keep])
    if not ys or sum(len(y) for y in ys) == 0:
        raise TrainingError("no labelled frame in the episodes: nothing to fit the task's reward head on")
    return torch.cat(xs), torch.cat(ys)


def fit(head: nn.Module, x: Tensor, y: Tensor, config: HeadConfig) -> dict[str, float]:
    """Re-initialise ``head`` (seeded, its output bias at the labels' mean) and fit it to ``y`` (N,) from ``x``
    (N, F') in place; returns the mean unit-variance NLL over all frames before (W's own head) and after."""
    def nll() -> float:
        with torch.no_grad():
            return float(L.reward_nll(head(x).squeeze(-1), y).mean())

    before = nll()
    gen = torch.Generator(device=x.device).manual_seed(config.seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        linears = [m for m in head.modules() if isinstance(m, nn.Linear)]
        for m in linears:
            m.reset_parameters()
    with torch.no_grad():  # start from the labels' mean: the steps go to what varies, not to the offset
        linears[-1].bias.fill_(float(y.mean()))
    opt = torch.optim.Adam(head.parameters(), lr=config.lr)
    for _ in range(config.steps):
        idx = torch.randint(0, len(y), (config.batch_size,), generator=gen, device=x.device)
        loss = L.reward_nll(head(x[idx]).squeeze(-1), y[idx]).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return {"train/head_nll_before": before, "train/head_nll": nll()}


def train(config: HeadConfig, world_model: str | Path, source: EpisodeSequences, out: str | Path) -> TrainResult:
    """W of ``world_model`` (a training output or its checkpoint) with its reward head refitted to the labelled
    episodes of ``source`` (one task's R_D), written to ``out/checkpoint`` (atomically; a rerun fits again) with
    ``out/head.json``. Every episode is checked before ``out`` is touched."""
    out = Path(out)
    if len(source) == 0:
        raise TrainingError("empty data set: no episodes to fit the task's reward head on")
    source.check()
    device = resolve_device(config.device)
    model, job = load(world_model, device)
    with claim(out, "swim worldmodel head"):
        x, y = head_inputs(model, source)
        model.requires_grad_(False)
        model.reward_head.requires_grad_(True)
        metrics = fit(model.reward_head, x, y, config)
        metrics.update({"train/frames": float(len(y)), "train/episodes": float(len(source))})
        ckpt.save(out / CHECKPOINT, config=job, model=model, step=config.steps)
        config.save(out / HEAD_CONFIG)
    return TrainResult(step=config.steps, metrics=metrics, out=out, model=model.eval(), precision=choice("float32", device))
