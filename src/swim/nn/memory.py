"""Process-wide setting of the C allocator for large tensors that are allocated and freed again and again.

A world-model rollout or training step allocates tensors of megabytes per step (GEMM outputs, features).
glibc's malloc serves blocks above its mmap threshold (128 KiB, raised adaptively to at most 32 MiB) with
fresh ``mmap`` calls and returns freed heap tops to the OS, so every such tensor is page-faulted and zeroed
by the kernel on first touch, every time: measured 1.3-1.4x of a 2000 x 12 bf16 rollout on 2 cores
(``benchmarks/bench_worldmodel.py``, ``--system-malloc`` for the default). Keeping freed memory costs at most
``trim_threshold`` bytes of resident memory beyond the peak in use.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_applied: tuple[int, int] | None = None


def retain_freed_memory(mmap_threshold: int = 256 << 20, trim_threshold: int = 512 << 20) -> bool:
    """Serve blocks up to ``mmap_threshold`` bytes from malloc's heap and keep up to ``trim_threshold`` freed
    bytes for reuse. Only glibc (Linux) has these knobs: returns whether the setting is in effect.

    The command line applies it at start; library users call it once before planning or training."""
    global _applied
    if _applied == (mmap_threshold, trim_threshold):
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and other C libraries have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    if not (mallopt(_M_MMAP_THRESHOLD, mmap_threshold) and mallopt(_M_TRIM_THRESHOLD, trim_threshold)):
        return False
    _applied = (mmap_threshold, trim_threshold)
    return True
