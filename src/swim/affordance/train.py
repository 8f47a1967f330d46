"""Training loop of G: streamed clip batches, AdamW with warm-up + cosine decay, autocast, checkpoints, resume, DDP.

Layout of ``OUT``: ``checkpoint/`` (config.json, model.safetensors, state.pt; replaced atomically),
``metrics.jsonl`` and ``tb/`` (TensorBoard). Rerunning the same command resumes from ``checkpoint/`` and
continues bitwise as if never stopped (CPU, float32 or bfloat16, same number of processes). Under
``torchrun --nproc_per_node K`` each process trains on its slice of every global batch (gradients
averaged by DDP); only rank 0 writes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import torch

from swim.affordance.config import AffordanceConfig, AffordanceModelConfig, AffordanceTrainConfig
from swim.affordance.data import ClipSamples, StepBatches
from swim.affordance.losses import losses
from swim.affordance.model import AffordanceModel
from swim.nn import precision as P
from swim.data.lock import claim
from swim.progress import progress_bar
from swim.training import checkpoint, distributed
from swim.training.contract import CHECKPOINT, TrainResult, check_resumable, checkpoint_dir
from swim.training.metrics import MetricsWriter, WindowMeans, log_progress
from swim.training.rng import seed_everything
from swim.training.schedule import warmup_cosine


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def train(
    config: AffordanceConfig,
    clips: str | Path,
    out: str | Path,
    *,
    stop_after: int | None = None,
    log: Callable[[str], None] = print,
) -> TrainResult:
    """Train G on the clips in ``clips`` into ``out`` (resuming if ``out/checkpoint`` exists; a resumed run may
    train longer, nothing else may change under it). ``stop_after``: quit after this many steps in total without
    saving, as a killed job would (for tests). The clips are checked before ``out`` is created or touched."""
    out = Path(out)
    t = config.train
    info = distributed.init(t.device)
    precision = P.choice(t.precision, info.device)
    if info.is_main:
        log(f"precision: {precision['requested']} -> {precision['resolved']} on {precision['device']} ({precision['reason']})")
    data = ClipSamples(clips, config)
    data.clips.check()  # every clip read once: bad data stops the run before OUT is created or touched
    if info.is_main and t.clip_fraction < 1.0:
        log(f"G trains on the first {len(data)} clips of {clips} (train.clip_fraction = {t.clip_fraction})")
    with claim(out, "swim affordance train"):
        return _train(data, out, config, stop_after, log, info, precision)


def make_optimizer(model: torch.nn.Module, t: AffordanceTrainConfig) -> torch.optim.AdamW:
    """G's AdamW: weight decay on the matrices and kernels, none on biases and norms."""
    decay = [p for p in model.parameters() if p.ndim > 1]
    other = [p for p in model.parameters() if p.ndim <= 1]
    return torch.optim.AdamW([{"params": decay, "weight_decay": t.weight_decay}, {"params": other, "weight_decay": 0.0}],
                             lr=t.lr)


def _train(data: ClipSamples, out: Path, config: AffordanceConfig, stop_after: int | None, log: Callable[[str], None],
           info: distributed.DistInfo, precision: dict[str, Any]) -> TrainResult:
    """The body of :func:`train`, inputs checked and ``out`` held."""
    t = config.train
    seed_everything(t.seed)
    model = AffordanceModel(config.model).to(info.device)
    optimizer = make_optimizer(model, t)
    ckpt = out / CHECKPOINT
    start = 0
    if checkpoint.exists(ckpt):
        check_resumable(checkpoint.read_config(ckpt, AffordanceConfig), config, ckpt, ["train.steps"])
        start = checkpoint.load(ckpt, model, optimizer).step
        if info.is_main:
            log(f"resuming {ckpt} at step {start}")
    ddp = distributed.wrap(model, info)
    end = t.steps if stop_after is None else min(t.steps, stop_after)
    sampler = StepBatches(len(data), t.batch_size, t.seed, start, end, distributed.shard_batch(t.batch_size, info))
    loader = torch.utils.data.DataLoader(
        data, batch_sampler=sampler, num_workers=t.workers, persistent_workers=t.workers > 0,
        pin_memory=info.device.type == "cuda",
    )
    metrics = MetricsWriter(out, resume_step=start if start else None, enabled=info.is_main)
    last: dict[str, float] = {}
    window = WindowMeans("train/clips_per_s", t.batch_size)
    step = start
    model.train()
    try:
        with progress_bar() as bar:
            task = bar.add_task("train G", total=t.steps, completed=start, status="")
            for batch in loader:
                batch = _to(batch, info.device)
                lr = warmup_cosine(step, t.steps, t.lr, 0.1)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                with P.autocast(precision["resolved"], info.device):
                    enc, traj = ddp(batch["image"], batch["grasp"])
                terms = losses(enc, traj, batch, t)
                optimizer.zero_grad(set_to_none=True)
                terms["total"].backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), t.grad_clip)
                optimizer.step()
                step += 1
                window.add({**{f"train/loss/{k}": v.detach() for k, v in terms.items()}, "train/grad_norm": grad_norm})
                last = log_progress(step, t.steps, t.log_every, window, metrics, bar, task, lr, digits=4) or last
                if info.is_main and (step % t.checkpoint_every == 0 or step == t.steps):
                    checkpoint.save(ckpt, config=config, model=model, optimizer=optimizer, step=step)
                distributed.barrier(info)
    finally:
        metrics.close()
    return TrainResult(step=step, metrics={**last, "train/clips": float(len(data))}, out=out, model=model, precision=precision)


def load(directory: str | Path, device: str | torch.device = "cpu") -> tuple[AffordanceModel, AffordanceConfig]:
    """A trained G and its config from a training output folder or its ``checkpoint/``; in eval mode."""
    directory = checkpoint_dir(directory)
    config = checkpoint.read_config(directory, AffordanceConfig)
    assert isinstance(config, AffordanceConfig)
    # the encoder's pretrained file was copied into the checkpoint's weights; do not require it again
    model_cfg = AffordanceModelConfig.from_dict({**config.model.to_dict(), "pretrained": ""})
    model = AffordanceModel(model_cfg)
    checkpoint.load_weights(directory, model)
    return model.to(device).eval(), config
