"""Training loop of W (pre-training on clips, fine-tuning on episodes), alone or under torchrun.

Determinism: global batch ``step`` holds the sequences :func:`~swim.worldmodel.data.batch_positions`
picks, each loaded with a generator and posterior noise that depend only on (seed, step, position).
So a run resumed from a checkpoint continues bitwise as if never stopped, and K DDP processes (each
taking a contiguous slice of the global batch, losses normalised by the global counts) compute the
same update as one process on the whole batch. Micro-batches (``train.micro_batch``) split a process's share once
more, with the same normalisation: the optimiser steps on the whole batch's gradient, in less memory; ``auto``
sizes them from the device's memory at the first step (:func:`auto_micro_batch`).
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Callable

import torch
import torch.distributed as dist

from swim.data.lock import claim
from swim.machine import PeakMemory, memory_bytes
from swim.nn.precision import choice
from swim.progress import progress_bar
from swim.training import checkpoint as ckpt
from swim.training import distributed as D
from swim.training.contract import CHECKPOINT, TrainingError, TrainResult, check_resumable, checkpoint_dir
from swim.training.metrics import MetricsWriter
from swim.training.rng import seed_everything
from swim.worldmodel.config import TrainConfig, WorldModelJobConfig
from swim.worldmodel.data import SequenceSource, batch_positions, collate, sample_noise, sample_rng
from swim.worldmodel.model import WorldModel
from swim.worldmodel.pictures import reconstructions_and_rollouts, save_png

#: train.micro_batch for :func:`auto_micro_batch`, and the share of the device's memory it may fill
AUTO = -1
MEMORY_SHARE = 0.8

#: what a resumed run may change: how long to train, how often to log and save, where
RESUMABLE = ("train.iterations", "train.checkpoint_every", "train.log_every", "train.pictures", "train.device",
             "train.micro_batch")


def load(directory: str | Path, device: str | torch.device = "cpu") -> tuple[WorldModel, WorldModelJobConfig]:
    """A trained W and its job config from a training output folder or its ``checkpoint/``; in eval mode."""
    path = checkpoint_dir(directory)
    job = ckpt.read_config(path, WorldModelJobConfig)
    assert isinstance(job, WorldModelJobConfig)
    model = WorldModel(job.model)
    ckpt.load_weights(path, model)
    return model.to(device).eval(), job


def init_checkpoint(job: WorldModelJobConfig, init: str | Path) -> Path:
    """The checkpoint folder of ``--init`` (a training output or its ``checkpoint/``), checked to fit ``job``'s
    model and to hold whole weights; raises TrainingError or CheckpointError before anything is written."""
    init_path = checkpoint_dir(init)
    init_job = ckpt.read_config(init_path, WorldModelJobConfig)
    if init_job.model != job.model:  # type: ignore[attr-defined]
        raise TrainingError(
            f"--init {init}: its model config differs from this run's; use the same --preset / model --set "
            f"(init: {init_job.model}, here: {job.model})"  # type: ignore[attr-defined]
        )
    ckpt.verify_weights(init_path)
    return init_path


def train(
    job: WorldModelJobConfig,
    source: SequenceSource,
    out: str | Path,
    *,
    init: str | Path | None = None,
    on_step: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train (or resume) W on ``source``, writing ``out/checkpoint``, ``out/metrics.jsonl``, ``out/tb``,
    ``out/pictures``. A rerun with the same settings resumes from the last checkpoint; ``init`` (a
    checkpoint of the same architecture) seeds the weights of a fresh run (fine-tuning). Every sequence of
    ``source`` and the ``init`` checkpoint are checked before ``out`` is created or touched."""
    out = Path(out)
    cfg = job.train
    info = D.init(cfg.device)
    precision = choice(cfg.precision, info.device)  # what the model's autocast resolves cfg.precision to
    per_rank = D.shard_batch(cfg.batch_size, info)
    if len(source) == 0:
        raise TrainingError("empty data set: no sequences to train on")
    source.check()
    init_path = init_checkpoint(job, init) if init is not None else None
    with claim(out, "swim world-model training"):
        return _train(job, source, out, init_path, on_step, info, precision, per_rank)


def _train(job: WorldModelJobConfig, source: SequenceSource, out: Path, init_path: Path | None,
           on_step: Callable[[int], None] | None, info: D.DistInfo, precision: dict[str, Any], per_rank: slice) -> TrainResult:
    """The body of :func:`train`, inputs checked and ``out`` held."""
    cfg = job.train
    seed_everything(cfg.seed)  # the initial weights (a resumed run then restores the RNGs of its checkpoint)
    model = WorldModel(job.model).to(info.device)
    # fused: one C++ loop over all parameters, ~3x faster than the default on CPU (16 vs 49 ms per step at paper size)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, eps=cfg.eps, fused=True)
    step = 0
    resume = ckpt.exists(out / CHECKPOINT)
    if resume:
        check_resumable(ckpt.read_config(out / CHECKPOINT, WorldModelJobConfig), job, out / CHECKPOINT, RESUMABLE)
        step = ckpt.load(out / CHECKPOINT, model, opt).step
    elif init_path is not None:
        ckpt.load_weights(init_path, model)
    net = D.wrap(model, info)
    total = cfg.iterations * cfg.batches_per_iteration
    writer = MetricsWriter(out, resume_step=step if resume else None, enabled=info.is_main)
    picture_batch = collate([source.load(i, sample_rng(cfg.seed, 0, i)) for i in range(min(4, len(source)))]) \
        if cfg.pictures and info.is_main else None
    window: dict[str, list[float]] = {}
    metrics_out: dict[str, float] = {}
    run_cfg = cfg  # with auto resolved at the first step
    try:
        with progress_bar() as bar:
            task = bar.add_task("world model", total=total, completed=step, status="")
            while step < total:
                positions = batch_positions(len(source), cfg.batch_size, step, cfg.seed)
                mine = range(per_rank.start, per_rank.stop)
                items = [source.load(int(positions[p]), sample_rng(cfg.seed, step, p)) for p in mine]
                noise = [sample_noise(cfg.seed, step, p, max(len(it.frames) for it in items), model.rssm.noise_shape(),
                                      job.model.stoch_kind) for p in mine]
                if run_cfg.micro_batch == AUTO:
                    micro = auto_micro_batch(net, model, items, noise, cfg, info, opt)
                    run_cfg = cfg.with_overrides({"micro_batch": str(micro)})
                metrics = _accumulate(net, items, noise, run_cfg, info, opt)
                grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                step += 1
                metrics["grad_norm"] = grad_norm.detach()
                values = _reduce(metrics, info)
                for k, v in values.items():
                    window.setdefault(k, []).append(v)
                if step % cfg.log_every == 0 or step == total:
                    metrics_out = {f"train/{k}": sum(v) / len(v) for k, v in window.items()}
                    metrics_out["train/iteration"] = step / cfg.batches_per_iteration
                    metrics_out["train/micro_batch"] = float(run_cfg.micro_batch)
                    writer.write(step, metrics_out)
                    window.clear()
                bar.update(task, advance=1, status=f"loss {values['loss/total']:.1f}")
                iteration_done = step % cfg.batches_per_iteration == 0
                if step == total or (iteration_done and (step // cfg.batches_per_iteration) % cfg.checkpoint_every == 0):
                    _save(out, job, model, opt, step, info, picture_batch)
                if on_step is not None:
                    on_step(step)
    finally:
        writer.close()
    return TrainResult(step=step, metrics=metrics_out, out=out, model=model, precision=precision)


def _accumulate(net: torch.nn.Module, items: list, noise: list[torch.Tensor], cfg: TrainConfig, info: D.DistInfo,
                opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """Zero the gradient and accumulate this process's batch ``items`` (with their posterior ``noise``, (T, n) each)
    into it, ``cfg.micro_batch`` sequences a pass (0: all at once). Every pass's loss terms are normalised by the
    whole batch's counts, so the accumulated gradient is the whole batch's. Returns the batch's metrics."""
    size = cfg.micro_batch if cfg.micro_batch > 0 else len(items)
    chunks = [range(i, min(len(items), i + size)) for i in range(0, len(items), size)]
    batch = collate(items)
    den = _denominators(batch, info) if info.distributed or len(chunks) > 1 else None
    frames = batch["mask"].sum().clamp(min=1)
    opt.zero_grad(set_to_none=True)
    total: dict[str, torch.Tensor] = {}
    for k, chunk in enumerate(chunks):
        part = {key: v.to(info.device) for key, v in collate([items[i] for i in chunk]).items()}
        T = part["images"].shape[1]
        eps = torch.stack([noise[i][:T] for i in chunk]).to(info.device)
        # DDP all-reduces the gradient on the last pass only
        with net.no_sync() if info.distributed and k < len(chunks) - 1 else contextlib.nullcontext():
            loss, metrics = net(part, eps, cfg, den)
            loss.backward()
        share = part["mask"].sum() / frames  # the means that no denominator normalises: weighted by frames
        for name, v in metrics.items():
            total[name] = total.get(name, 0.0) + (v if name.startswith("loss/") else v * share)
    return total


def auto_micro_batch(net: torch.nn.Module, model: WorldModel, items: list, noise: list[torch.Tensor], cfg: TrainConfig,
                     info: D.DistInfo, opt: torch.optim.Optimizer) -> int:
    """``train.micro_batch = auto``: 0 (this process's ``items`` in one pass) where they fit in :data:`MEMORY_SHARE` of
    the device's memory, else the most sequences a pass that do. Measured on the longest sequences: the peak memory
    of a pass over one and over two (``t1``, ``t2``), plus the Adam state the first step adds (two copies of the
    weights); a pass of n takes ``t1 + (n - 1) (t2 - t1)``. The gradients are zeroed after; no random state is
    drawn. Raises TrainingError when one sequence does not fit."""
    longest = sorted(range(len(items)), key=lambda i: -len(items[i].frames))[:2]
    whole = cfg.with_overrides({"micro_batch": "0"})
    peaks = []
    for n in (1, 2)[: len(longest)]:
        with PeakMemory(info.device) as peak:
            _accumulate(net, [items[i] for i in longest[:n]], [noise[i] for i in longest[:n]], whole, info, opt)
        peaks.append(peak.peak)
    opt.zero_grad(set_to_none=True)
    adam = 2 * sum(p.numel() * p.element_size() for p in model.parameters())
    each = max(peaks[-1] - peaks[0], 0) if len(peaks) == 2 else peaks[0]
    first = peaks[0] + adam
    budget = MEMORY_SHARE * memory_bytes(info.device)
    if first > budget:
        raise TrainingError(f"train.micro_batch = auto: one sequence of {len(items[longest[0]].frames)} frames needs "
                            f"{first / 2**30:.1f} GiB, more than {MEMORY_SHARE:.0%} of this device's "
                            f"{budget / MEMORY_SHARE / 2**30:.1f} GiB; lower train.seq_len or the model's sizes")
    fits = len(items) if each == 0 else 1 + int((budget - first) // each)
    return 0 if fits >= len(items) else fits


def _denominators(batch: dict[str, torch.Tensor], info: D.DistInfo) -> dict[str, torch.Tensor]:
    """Frame counts per loss term of this process's whole batch, under DDP the global counts divided by the world
    size (DDP averages the ranks' gradients)."""
    mask = batch["mask"]
    rmask = mask & batch["reward_mask"] if "reward_mask" in batch else torch.zeros_like(mask)
    later = mask[:, 1:]
    counts = torch.stack([mask.sum(), mask.sum(), rmask.sum(), later.sum(), rmask[:, 1:].sum()]).double()
    if info.distributed:
        dist.all_reduce(counts)
        counts = counts / info.world_size
    return dict(zip(("image", "kl", "reward", "open_kl", "open_reward"), counts))


def _reduce(metrics: dict[str, torch.Tensor], info: D.DistInfo) -> dict[str, float]:
    """Metrics as floats, averaged over DDP ranks (for the loss terms, normalised by the global
    counts, that average is exactly the global mean)."""
    keys = sorted(metrics)
    vec = torch.stack([metrics[k].detach().float().reshape(()) for k in keys])
    if info.distributed:
        dist.all_reduce(vec)
        vec = vec / info.world_size
    return {k: float(v) for k, v in zip(keys, vec)}


def _save(out: Path, job: WorldModelJobConfig, model: WorldModel, opt: torch.optim.Optimizer, step: int,
          info: D.DistInfo, picture_batch: dict[str, torch.Tensor] | None) -> None:
    if info.is_main:
        ckpt.save(out / CHECKPOINT, config=job, model=model, optimizer=opt, step=step)
        if picture_batch is not None:
            save_png(out / "pictures" / f"step_{step:08d}.png", reconstructions_and_rollouts(model, picture_batch))
    D.barrier(info)
