"""``swim info``: what a bug report needs: the CPU and its flags, versions, threads, precision, rendering, GPUs."""

from __future__ import annotations

import argparse
import os
import platform
from typing import Any

from swim.cli.common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="this machine as swim sees it (CPU flags, versions, what precision auto picks, GPUs)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def collect() -> dict[str, Any]:
    """Everything ``swim info`` prints, as a JSON-able dict."""
    import torch

    from swim import __version__, machine
    from swim.nn import precision as P

    gpus = machine.gpus()
    return {
        "swim": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": {"model": machine.cpu_name(), "cores": os.cpu_count(), "flags": machine.relevant_flags(),
                "torch_capability": machine.cpu_capability()},
        "versions": machine.package_versions(),
        "torch_threads": torch.get_num_threads(),
        "precision": {
            "SWIM_PRECISION": os.environ.get(P.ENV),
            "cache": str(P.cache_path()),
            "probe": P.cpu_probe(),
            "float32_gemm": P.float32_gemm(),
            "auto": {"cpu": P.choice("auto", "cpu"), **({"cuda": P.choice("auto", "cuda")} if gpus else {})},
        },
        "MUJOCO_GL": os.environ.get("MUJOCO_GL") or "egl (unset: swim's default)",
        "gpus": gpus,
    }


def run(args: argparse.Namespace) -> int:
    info = collect()
    if args.json:
        print_json(info)
        return 0
    cpu, prec, probe = info["cpu"], info["precision"], info["precision"]["probe"]
    flags = ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in cpu["flags"].items())
    print(f"swim {info['swim']}, python {info['python']} on {info['platform']}")
    print(f"cpu: {cpu['model']} ({cpu['cores']} logical cores); torch CPU capability {cpu['torch_capability']}")
    print(f"cpu flags: {flags}")
    print("versions: " + ", ".join(f"{k} {v or 'not installed'}" for k, v in info["versions"].items()))
    print(f"torch threads: {info['torch_threads']}")
    for device, c in prec["auto"].items():
        print(f"precision auto on {device}: {c['resolved']}; {c['reason']}")
    print(f"precision probe: {probe['size']}x{probe['size']} matmul, float32 {1e3 * probe['float32_s']:.2f} ms, "
          f"bfloat16 {1e3 * probe['bfloat16_s']:.2f} ms (bf16 {probe['speedup']:.2f}x float32; "
          f"{'cached' if probe['cached'] else 'measured now'}, {prec['cache']})")
    gemm = prec["float32_gemm"]
    print(f"float32 linears: {gemm['kernel']} ({gemm['reason']})")
    print(f"SWIM_PRECISION: {prec['SWIM_PRECISION'] or 'unset'}")
    print(f"MUJOCO_GL: {info['MUJOCO_GL']}")
    print(f"gpus: {', '.join(info['gpus']) or 'none'}")
    return 0
