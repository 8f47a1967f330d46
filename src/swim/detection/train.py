"""Training of the learned detector: labelled renders in memory, AdamW with cosine decay, checkpoints, resume.

Layout of ``OUT``: ``checkpoint/`` (config.json, model.safetensors, state.pt with the object names; replaced
atomically), ``metrics.jsonl`` and ``tb/``. Rerunning the same command resumes from ``checkpoint/``. The network
is small (about 0.1 GFLOP an image at 128 px): it trains in float32 on any CPU.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from swim.data.lock import claim
from swim.config import ConfigError
from swim.detection.base import DetectionError
from swim.detection.config import DetectorConfig
from swim.detection.data import augment, read_split, targets, to_input
from swim.detection.losses import losses
from swim.detection.model import BoxNet
from swim.progress import progress_bar
from swim.training import checkpoint
from swim.training.contract import CHECKPOINT, TrainResult, check_resumable, checkpoint_dir
from swim.training.metrics import MetricsWriter, WindowMeans, log_progress
from swim.training.rng import seed_everything
from swim.training.schedule import warmup_cosine


def train(config: DetectorConfig, renders: str | Path, out: str | Path, *, stop_after: int | None = None,
          log: Callable[[str], None] = print) -> TrainResult:
    """Train the detector on the ``train-*.npz`` renders in ``renders`` into ``out`` (resuming from
    ``out/checkpoint``; only the step count may change under a resumed run). ``stop_after``: quit after this many
    steps in all without saving, as a killed job would (tests). The renders are read before ``out`` is touched."""
    data = read_split(renders, "train")
    with claim(Path(out), "swim detector train"):
        return _train(config, data, Path(out), stop_after, log)


def _train(config: DetectorConfig, data: dict[str, np.ndarray], out: Path, stop_after: int | None,
           log: Callable[[str], None]) -> TrainResult:
    t, mc = config.train, config.model
    seed_everything(t.seed)
    names = [str(n) for n in data["names"]]
    model = BoxNet(mc, names)
    decay = [p for p in model.parameters() if p.ndim > 1]
    other = [p for p in model.parameters() if p.ndim <= 1]
    optimizer = torch.optim.AdamW([{"params": decay, "weight_decay": t.weight_decay},
                                   {"params": other, "weight_decay": 0.0}], lr=t.lr)
    ckpt = out / CHECKPOINT
    start = 0
    if checkpoint.exists(ckpt):
        check_resumable(checkpoint.read_config(ckpt, DetectorConfig), config, ckpt, ["train.steps", "train.log_every"])
        start = checkpoint.load(ckpt, model, optimizer).step
        log(f"resuming {ckpt} at step {start}")
    images = to_input(data["images"], mc.input_size)  # (N, 3, S, S): resized once
    boxes, visible = torch.from_numpy(data["boxes"]).float(), torch.from_numpy(data["visible"])
    end = t.steps if stop_after is None else min(t.steps, stop_after)
    metrics = MetricsWriter(out, resume_step=start if start else None)
    last: dict[str, float] = {}
    window, step = WindowMeans("train/images_per_s", t.batch_size), start
    model.train()
    try:
        with progress_bar() as bar:
            task = bar.add_task("train the detector", total=t.steps, completed=start, status="")
            while step < end:
                gen = torch.Generator().manual_seed(t.seed * 1_000_003 + step)  # batch s depends on s alone: resumable
                idx = torch.randint(len(images), (t.batch_size,), generator=gen)
                x, b, v = augment(images[idx], boxes[idx], visible[idx], t, gen)
                terms = losses(model(x), targets(b, v, mc.output_size, t.heatmap_sigma), v, t.scale_size)
                lr = warmup_cosine(step, t.steps, t.lr, 0.05)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                optimizer.zero_grad(set_to_none=True)
                terms["total"].backward()
                optimizer.step()
                step += 1
                window.add({f"train/loss/{k}": val.detach() for k, val in terms.items()})
                last = log_progress(step, t.steps, t.log_every, window, metrics, bar, task, lr) or last
                if step % t.checkpoint_every == 0 or step == t.steps:
                    checkpoint.save(ckpt, config=config, model=model, optimizer=optimizer, step=step, extra={"names": names})
    finally:
        metrics.close()
    return TrainResult(step=step, metrics=last, out=out, model=model.eval(), precision={"requested": "float32",
                       "resolved": "float32", "device": "cpu", "reason": "a small network: float32 on every CPU"})


RETRAIN = "train the detector again (`swim detector train --out DIR`, or swim run's `detector` stage)"
#: the fix when a learned detector's folder (``--detector``, region.source = learned) is given another folder
GIVE_A_DETECTOR = ("give the folder `swim detector train --out DIR` wrote (or a run's stages/detector); OWLv2 / "
                   "Grounding DINO weights need --open-vocab (region.source = open_vocab)")


def load(directory: str | Path) -> tuple[BoxNet, DetectorConfig]:
    """A trained detector network (its object names in ``.names``) and its config, from a training output folder or
    its ``checkpoint/``; in eval mode. A missing or incomplete folder, damaged files, a checkpoint of another model
    (G, W) and weights that do not fit the config are refused in one line naming the file and the fix."""
    directory = checkpoint_dir(directory)
    if not directory.is_dir():
        if directory.exists():
            raise DetectionError(f"{directory}: is a file, not a detector folder; {GIVE_A_DETECTOR}")
        raise DetectionError(f"{directory}: no such detector folder; train one with `swim detector train --out DIR` "
                             "(swim run trains it as its `detector` stage)")
    try:
        config = checkpoint.read_config(directory, DetectorConfig)
    except ConfigError as exc:
        state = directory / checkpoint.STATE
        try:
            other = f"no {checkpoint.STATE}" if not state.exists() and not (directory / NAMES).is_file() else \
                f"{checkpoint.STATE} holds no object 'names'" if _names(directory) is None else ""
        except checkpoint.CheckpointError:
            other = ""  # state.pt is damaged too: the config's error comes first
        if other:
            raise DetectionError(f"{directory}: not a learned detector ({checkpoint.CONFIG} is not a DetectorConfig, "
                                 f"{other}: the folder of another model); {GIVE_A_DETECTOR}") from exc
        raise ConfigError(f"{exc}; the detector's config is damaged or from another version of swim: {RETRAIN}") from exc
    assert isinstance(config, DetectorConfig)
    try:
        names = _names(directory)
        if names is None:
            raise DetectionError(f"{directory / checkpoint.STATE}: holds no object 'names'; not a learned detector's "
                                 f"checkpoint: {GIVE_A_DETECTOR}")
        model = BoxNet(config.model, names)
        checkpoint.load_weights(directory, model)
    except checkpoint.CheckpointError as exc:  # state.pt or model.safetensors missing, damaged, of another shape
        raise checkpoint.CheckpointError(f"{exc}; {RETRAIN}") from exc
    return model.eval(), config


#: the object names beside the weights where a folder holds no optimiser state (an agent folder: swim.agent)
NAMES = "names.json"


def _names(directory: Path) -> list[str] | None:
    """The object names a detector checkpoint keeps in its state.pt (or in names.json beside the weights, where the
    folder has no state.pt); None when it holds none (a checkpoint of G or W). A missing or damaged state.pt raises
    read_state's CheckpointError naming it."""
    if (directory / NAMES).is_file() and not (directory / checkpoint.STATE).exists():
        try:
            names = json.loads((directory / NAMES).read_text())
        except ValueError:
            raise DetectionError(f"{directory / NAMES}: not JSON; the folder is damaged: {GIVE_A_DETECTOR}") from None
    else:
        names = checkpoint.read_state(directory)["extra"].get("names")
    ok = isinstance(names, list) and names and all(isinstance(n, str) and n.strip() for n in names)
    return list(names) if ok else None
