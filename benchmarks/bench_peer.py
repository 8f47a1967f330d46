"""swim's world model W side by side with dreamerv3-torch's (NM512/dreamerv3-torch), in one process with the
repetitions interleaved: the planner's rollout (2000 sequences x 12 steps from one state, given the actions)
and one training step (forward + backward + optimiser step, 64x64 images, batch 16 x 10).

    DREAMER_TORCH=/path/to/dreamerv3-torch PYTHONPATH=src python benchmarks/bench_peer.py \
        [--threads 2] [--reps 5] [--precision float32|auto|bfloat16] [--compile] [--json out.json]

The peer is imported from the checkout that ``DREAMER_TORCH`` names (a checkout outside this repository;
none of its code is in swim; measured against commit 6ef8646). Requirements of the peer, not of swim:
``ruamel.yaml`` (to read its ``configs.yaml``; ``pip install ruamel.yaml``) and ``tensorboard`` (its
``tools.py`` imports ``torch.utils.tensorboard``; swim depends on tensorboard already).

The peer is built as its ``dreamer.py`` builds it (``configs.yaml``'s defaults through its ``tools.args_type``)
with the sizes overridden to swim's (the paper's RSSM): deter 600, continuous (Gaussian) stoch 50, hidden 600,
9-d actions, 64x64 images, reward-head width 400, on the CPU, float32. What stays the peer's own (its design,
not tuned): SiLU + LayerNorm in every layer, the 255-bin symlog reward head and the continuation head, free
bits on separate dynamics/representation KLs, plain Adam (lr 1e-4) with clipping at 1000, its per-step
scan that concatenates the outputs, and the metrics its ``_train`` computes. swim's side is ``WorldModelConfig()``:
the paper's RSSM with the 64x64 conv pair (the ``paper`` preset's 128x128 NVAE pair is not comparable with the
peer's 64x64 convs), trained as swim's trainer does (``bench_worldmodel.trainer``).

Rollouts: swim's ``WorldModel.imagine`` (prior mean); the peer's ``RSSM.img_step`` scanned with the mode
(``sample=False``: the same work as swim) and its ``imagine_with_action`` as shipped (samples); the ratio
against the peer uses its faster variant. The machine may be shared: seconds are this process's CPU seconds per
thread (best of ``--reps``; medians in the json), so compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import sys
import types
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from bench_worldmodel import compare, flops, train_batch, trainer
from swim import machine
from swim.nn.memory import retain_freed_memory
from swim.nn.precision import choice
from swim.worldmodel.config import WorldModelConfig
from swim.worldmodel.model import WorldModel

ENV = "DREAMER_TORCH"
PEER_FILES = ("models.py", "networks.py", "tools.py", "configs.yaml")
#: the issue's targets (issue 12): swim's speed-up over the peer on a CPU without AMX
TARGETS = {"rollout": 1.3, "train_step": 1.6}


def peer_checkout(value: str | None) -> Path:
    """The dreamerv3-torch checkout named by ``value`` (the ``DREAMER_TORCH`` variable); SystemExit naming
    the variable if it is unset or not such a checkout."""
    if not value:
        raise SystemExit(f"bench_peer: {ENV} is not set: set it to a checkout of NM512/dreamerv3-torch, "
                         f"e.g. {ENV}=/path/to/dreamerv3-torch (the peer is not part of swim)")
    path = Path(value).expanduser()
    missing = [f for f in PEER_FILES if not (path / f).is_file()]
    if missing:
        raise SystemExit(f"bench_peer: {ENV}={value} is not a dreamerv3-torch checkout "
                         f"({', '.join(missing)} missing there)")
    return path.resolve()


def import_peer(path: Path) -> tuple[types.ModuleType, types.ModuleType]:
    """The peer's ``models`` and ``tools`` modules, imported from ``path``."""
    sys.path.insert(0, str(path))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # deprecation noise of the peer's imports
            models, tools = importlib.import_module("models"), importlib.import_module("tools")
    except ImportError as exc:
        raise SystemExit(f"bench_peer: importing dreamerv3-torch from {ENV}={path} failed ({exc}); install what "
                         "it names (a requirement of the peer, not of swim)") from exc
    finally:
        sys.path.remove(str(path))
    for mod in (models, tools):
        if Path(mod.__file__).resolve().parent != path:
            raise SystemExit(f"bench_peer: the module {mod.__name__!r} came from {mod.__file__}, not from {ENV}={path}")
    return models, tools


def peer_config(path: Path, tools: types.ModuleType, cfg: WorldModelConfig) -> argparse.Namespace:
    """``configs.yaml``'s defaults, converted as the peer's ``dreamer.py`` converts them, with swim's sizes."""
    try:
        from ruamel.yaml import YAML
    except ImportError as exc:
        raise SystemExit("bench_peer: reading dreamerv3-torch's configs.yaml needs ruamel.yaml (a requirement of "
                         "the peer, not of swim): pip install ruamel.yaml") from exc
    defaults = YAML(typ="safe", pure=True).load((path / "configs.yaml").read_text())["defaults"]
    defaults.update(dyn_deter=cfg.deter, dyn_stoch=cfg.stoch, dyn_hidden=cfg.hidden, dyn_discrete=False,
                    units=cfg.reward_hidden, size=[cfg.image_size, cfg.image_size], device="cpu", compile=False,
                    precision=32)
    config = argparse.Namespace(**{k: tools.args_type(v)(v) for k, v in defaults.items()})
    config.num_actions = 9
    return config


def build_peer(models: types.ModuleType, config: argparse.Namespace) -> torch.nn.Module:
    """The peer's ``models.WorldModel`` for 64x64 RGB observations (its construction prints are dropped)."""
    size = tuple(config.size)
    space = lambda shape: types.SimpleNamespace(shape=shape)  # noqa: E731  (gym spaces: only .shape is read)
    obs_space = types.SimpleNamespace(spaces={"image": space((*size, 3)), "is_first": space((1,)),
                                              "is_last": space((1,)), "is_terminal": space((1,))})
    with contextlib.redirect_stdout(io.StringIO()):
        return models.WorldModel(obs_space, None, 0, config)


def peer_start(wm: torch.nn.Module, image: torch.Tensor) -> dict[str, torch.Tensor]:
    """The peer's posterior state (batch 1) after one uint8 image (3, H, W)."""
    with torch.inference_mode():
        x = image.permute(1, 2, 0)[None, None].float() / 255.0
        embed = wm.encoder({"image": x})[:, 0]
        post, _ = wm.dynamics.obs_step(None, None, embed, torch.ones(1), sample=False)
    return post


def peer_imagine(wm: torch.nn.Module, tools: types.ModuleType, state: dict[str, torch.Tensor],
                 acts: torch.Tensor, sample: bool) -> torch.Tensor:
    """The peer's prior rollout of ``acts`` (N, H, 9) from one state -> features (N, H, F): its
    ``imagine_with_action`` (sampled) or the same scan of ``img_step`` with the mode."""
    dyn = wm.dynamics
    with torch.inference_mode():
        start = {k: v.expand(acts.shape[0], *v.shape[1:]) for k, v in state.items()}
        if sample:
            prior = dyn.imagine_with_action(acts, start)
        else:
            step = lambda prev, act: dyn.img_step(prev, act, sample=False)  # noqa: E731
            prior = {k: v.transpose(0, 1) for k, v in tools.static_scan(step, [acts.transpose(0, 1)], start)[0].items()}
        return dyn.get_feat(prior)


def peer_batch(batch: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """swim's training batch in the peer's layout (numpy, images (B, T, H, W, 3), an action per frame)."""
    B, T = batch["images"].shape[:2]
    actions = torch.cat([torch.zeros(B, 1, 9), batch["actions"]], 1)
    is_first = torch.zeros(B, T)
    is_first[:, 0] = 1
    return {"image": batch["images"].permute(0, 1, 3, 4, 2).numpy(), "action": actions.numpy(),
            "reward": batch["reward"].numpy(), "discount": np.ones((B, T), np.float32),
            "is_first": is_first.numpy(), "is_terminal": np.zeros((B, T), np.float32)}


def row(times: dict[str, dict[str, float]], peer: str, swim: str, gflop: dict[str, float]) -> dict[str, Any]:
    """One comparison: seconds, the peer/swim ratio (best and median) and GFLOP/s of each side."""
    p, s = times[peer], times[swim]
    return {"peer": peer, "swim": swim, "peer_s": p["cpu_s"], "swim_s": s["cpu_s"],
            "peer_s_median": p["cpu_s_median"], "swim_s_median": s["cpu_s_median"],
            "ratio": p["cpu_s"] / s["cpu_s"], "ratio_median": p["cpu_s_median"] / s["cpu_s_median"],
            "peer_gflops_per_s": gflop[peer] / p["cpu_s"], "swim_gflops_per_s": gflop[swim] / s["cpu_s"]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--proposals", type=int, default=2000)
    ap.add_argument("--horizon", type=int, default=12)
    ap.add_argument("--precision", default="float32", help="swim's precision: float32 (default), auto or bfloat16; "
                    "the peer runs float32 (its other precision is CUDA autocast)")
    ap.add_argument("--compile", action="store_true", help="also time swim's rollout after compile_imagine()")
    ap.add_argument("--json", help="write the results here too")
    args = ap.parse_args(argv)
    path = peer_checkout(os.environ.get(ENV))
    models, tools = import_peer(path)
    precision = choice(args.precision)
    retained = retain_freed_memory()  # as swim's commands do; process-wide, so the peer's code gets it too
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore", message=r".*torch\.cuda\.amp\.", category=FutureWarning)
    load0 = os.getloadavg()

    torch.manual_seed(0)
    cfg = WorldModelConfig()
    swim_wm = WorldModel(cfg).eval()
    peer_cfg = peer_config(path, tools, cfg)
    peer_wm = build_peer(models, peer_cfg)
    image = torch.randint(0, 256, (3, cfg.image_size, cfg.image_size), dtype=torch.uint8)
    acts = torch.rand(args.proposals, args.horizon, 9)

    # --- the planner's rollout from one state ---
    swim_start = swim_wm.observe(image[None, None], torch.zeros(1, 0, 9))[0, 0]
    start = peer_start(peer_wm, image)
    fns: dict[str, Callable[[], object]] = {
        "peer_mode": lambda: peer_imagine(peer_wm, tools, start, acts, sample=False),
        "peer_sampled": lambda: peer_imagine(peer_wm, tools, start, acts, sample=True),
        "swim": lambda: swim_wm.imagine(swim_start, acts, precision=precision["resolved"]),
    }
    if args.compile:
        compiled = WorldModel(cfg).eval()
        compiled.load_state_dict(swim_wm.state_dict())
        compiled.compile_imagine()
        compiled.imagine(swim_start, acts, precision=precision["resolved"])  # compiles (or loads inductor's cache)
        fns["swim_compiled"] = lambda: compiled.imagine(swim_start, acts, precision=precision["resolved"])
    roll_gflop = {k: flops(fn) / 1e9 for k, fn in fns.items()}
    roll = compare(fns, args.reps)

    # --- one training step, batch 16 x 10 at 64x64, on the same frames ---
    B, T = 16, 10
    batch = train_batch(B, T, cfg.image_size)
    data = peer_batch(batch)
    steps = {"peer": lambda: peer_wm._train(data),
             "swim": trainer(cfg, WorldModel(cfg).state_dict(), precision["resolved"], batch)}
    step_gflop = {k: flops(fn) / 1e9 for k, fn in steps.items()}
    train = compare(steps, args.reps)

    peer_roll = min(("peer_mode", "peer_sampled"), key=lambda k: roll[k]["cpu_s"])
    rows = {"rollout": row(roll, peer_roll, "swim", roll_gflop),
            "rollout_peer_mode": row(roll, "peer_mode", "swim", roll_gflop),
            "rollout_peer_sampled": row(roll, "peer_sampled", "swim", roll_gflop),
            "train_step": row(train, "peer", "swim", step_gflop)}
    if args.compile:
        rows["rollout_swim_compiled"] = row(roll, peer_roll, "swim_compiled", roll_gflop)
    out: dict[str, Any] = {
        "cpu": machine.cpu_name(), "cpu_flags": machine.relevant_flags(), "torch": torch.__version__,
        "threads": torch.get_num_threads(), "swim_precision": precision, "peer_precision": "float32",
        "peer": {"checkout": str(path), "overrides": {k: vars(peer_cfg)[k] for k in
                 ("dyn_deter", "dyn_stoch", "dyn_hidden", "dyn_discrete", "units", "size", "device")}},
        "malloc_retains_freed_memory": retained, "reps": args.reps,
        "rollout_shape": [args.proposals, args.horizon], "train_batch": [B, T, cfg.image_size],
        "gflop": {"rollout": roll_gflop, "train_step": step_gflop},
        "times": {"rollout": roll, "train_step": train}, "rows": rows,
        "targets": {k: {"ratio": rows[k]["ratio"], "target": v, "met": rows[k]["ratio"] >= v} for k, v in TARGETS.items()},
        "load_average": {"start": load0, "end": os.getloadavg()},
        "note": "seconds: best CPU seconds per thread over the reps (the machine may be shared); compare ratios",
    }
    print_table(out)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


def print_table(out: dict[str, Any]) -> None:
    """The comparison as a Markdown table, headed by the machine."""
    flags = ", ".join(f for f, on in out["cpu_flags"].items() if on) or "none of the listed"
    print(f"CPU: {out['cpu']} (flags: {flags}); torch {out['torch']}; {out['threads']} threads; "
          f"swim precision {out['swim_precision']['resolved']} (asked {out['swim_precision']['requested']}), peer float32")
    print(f"load average {out['load_average']['start'][0]:.2f} -> {out['load_average']['end'][0]:.2f}; "
          f"best of {out['reps']} CPU s per thread (median)\n")
    names = {"rollout": f"rollout {out['rollout_shape'][0]} x {out['rollout_shape'][1]} (peer: faster variant)",
             "rollout_peer_mode": "rollout, peer img_step mode (same work)",
             "rollout_peer_sampled": "rollout, peer imagine_with_action (sampled)",
             "rollout_swim_compiled": "rollout, swim compile_imagine()",
             "train_step": "training step, batch {} x {} at {}x{}".format(*out["train_batch"], out["train_batch"][2])}
    print("| work | peer s | swim s | peer/swim | peer GFLOP/s | swim GFLOP/s |")
    print("|---|---|---|---|---|---|")
    for key, r in out["rows"].items():
        print(f"| {names[key]} | {r['peer_s']:.3f} ({r['peer_s_median']:.3f}) | {r['swim_s']:.3f} ({r['swim_s_median']:.3f}) "
              f"| {r['ratio']:.2f}x ({r['ratio_median']:.2f}x) | {r['peer_gflops_per_s']:.0f} | {r['swim_gflops_per_s']:.0f} |")
    print()
    for k, t in out["targets"].items():
        print(f"target {k}: swim >= {t['target']}x the peer: {'met' if t['met'] else 'NOT met'} ({t['ratio']:.2f}x)")


if __name__ == "__main__":
    main()
