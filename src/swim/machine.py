"""What the machine is: CPU model and SIMD flags, installed versions of the key packages, GPUs.

Shared by ``swim info`` (bug reports), ``swim run``'s results.json and the precision probe
(:mod:`swim.nn.precision`), so all three name the machine the same way.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import platform
from pathlib import Path
from typing import Any

#: the x86 CPU flags that decide how fast float32 and bf16 matmuls run
RELEVANT_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")
#: distributions whose versions a result depends on (opencv as the headless wheel pyproject.toml names)
KEY_PACKAGES = ("torch", "mujoco", "numpy", "scikit-learn", "safetensors", "opencv-python-headless")


@functools.cache
def _cpuinfo() -> dict[str, str]:
    """The first processor block of /proc/cpuinfo as {field: value} (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return {}
    out: dict[str, str] = {}
    for line in text.split("\n\n")[0].splitlines():
        key, sep, value = line.partition(":")
        if sep:
            out[key.strip().lower()] = value.strip()
    return out


def cpu_model() -> str:
    """The CPU's model string (``model name`` of /proc/cpuinfo, else what the platform says)."""
    info = _cpuinfo()
    return info.get("model name") or info.get("hardware") or platform.processor() or platform.machine() or "unknown"


def cpu_id() -> str:
    """The vendor's family and model numbers (x86), e.g. ``family 25 model 1``: "AMD EPYC" alone names Zen 3 and
    Zen 5 parts alike, whose float32 and bf16 speeds differ; empty where /proc/cpuinfo has none."""
    info = _cpuinfo()
    if "cpu family" not in info:
        return ""
    return f"family {info['cpu family']} model {info.get('model', '?')}"


def cpu_name() -> str:
    """The model string with the family and model numbers where there are any, e.g. ``AMD EPYC (family 26 model 2)``."""
    ident = cpu_id()
    return f"{cpu_model()} ({ident})" if ident else cpu_model()


def cpu_capability() -> str:
    """torch's CPU dispatch level (``AVX2``, ``AVX512``, ``DEFAULT``, ...)."""
    import torch

    return str(torch.backends.cpu.get_cpu_capability())


def describe() -> dict[str, Any]:
    """What a measured figure depends on: the CPU (name, flags, torch's kernel capability), the usable cores and
    torch's thread count (for results.json beside each run's figures)."""
    import torch

    return {"cpu": cpu_name(), "flags": relevant_flags(), "torch_capability": cpu_capability(),
            "cores": usable_cores(), "torch_threads": torch.get_num_threads()}


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS keeps one, else every core)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def cpu_flags() -> frozenset[str]:
    """Every flag /proc/cpuinfo lists for the CPU (x86 ``flags``, ARM ``features``); empty elsewhere."""
    info = _cpuinfo()
    return frozenset((info.get("flags") or info.get("features") or "").split())


def relevant_flags() -> dict[str, bool]:
    """Which of :data:`RELEVANT_FLAGS` the CPU has."""
    flags = cpu_flags()
    return {f: f in flags for f in RELEVANT_FLAGS}


def package_versions(names: tuple[str, ...] = KEY_PACKAGES) -> dict[str, str | None]:
    """Installed version of each distribution (None: not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def gpus() -> list[str]:
    """Names of the CUDA devices torch sees (empty without CUDA)."""
    import torch

    return [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())] if torch.cuda.is_available() else []


def memory_bytes(device: Any = None) -> int:
    """Bytes of memory ``device`` has: a CUDA device's, else (the CPU, or None) the machine's physical memory (0
    where the OS does not say)."""
    if device is not None and getattr(device, "type", device) == "cuda":
        import torch

        return int(torch.cuda.get_device_properties(device).total_memory)
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


class PeakMemory:
    """The peak memory while the ``with`` block runs, in bytes (``.peak`` after it): on a CUDA ``device`` the
    allocator's peak (reset at the start), else this process's resident memory.

    On Linux the kernel's high-water mark (``VmHWM``) is reset at the start (``/proc/self/clear_refs``), so the
    figure is the block's own (``.own`` True). Elsewhere it is the process's peak so far (``ru_maxrss``), which may
    come from before the block, and 0 where the OS gives neither (Windows). Worker processes a block starts are not
    counted."""

    def __init__(self, device: Any = None) -> None:
        self.cuda = device is not None and getattr(device, "type", device) == "cuda"
        self.device = device

    def __enter__(self) -> "PeakMemory":
        if self.cuda:
            import torch

            torch.cuda.reset_peak_memory_stats(self.device)
            self.own = True
        else:
            self.own = _reset_high_water_mark()
        self.peak = 0
        return self

    def __exit__(self, *exc: object) -> None:
        if self.cuda:
            import torch

            self.peak = int(torch.cuda.max_memory_allocated(self.device))
        else:
            self.peak = _high_water_mark()


def _reset_high_water_mark() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _high_water_mark() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import resource
    except ImportError:  # Windows: no figure
        return 0
    import sys

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss if sys.platform == "darwin" else rss * 1024)  # bytes on macOS, KiB on Linux
