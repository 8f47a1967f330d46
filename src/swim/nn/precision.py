"""Numeric precision of every part: ``auto``, ``float32``, or ``bfloat16`` autocast, and what ``auto`` means here.

One vocabulary: ``auto``, ``float32``, ``bfloat16`` (``fp32`` and ``bf16`` are read as aliases of the
last two, so old configs and flags still work). ``float32`` and ``bfloat16`` are always honoured as
given; ``auto`` is resolved at the point of use, once per process and device type:

* CUDA: ``bfloat16`` when ``torch.cuda.is_bf16_supported()``, else ``float32``;
* CPU: ``bfloat16`` only when the CPU does bf16 natively (``amx_bf16`` / ``avx512_bf16`` on x86, ``bf16``
  on ARM) *and* a timed probe (256 x 256 matmuls, best of 3, in both dtypes) measures bf16 at least
  :data:`MIN_SPEEDUP` x faster; elsewhere bf16 is emulated and many times slower, so ``float32``. The probe's
  timings are cached per machine (CPU model, torch's CPU capability, torch version) in a JSON file:
  ``$SWIM_PRECISION_CACHE``, else ``$XDG_CACHE_HOME/swim/precision.json`` (``~/.cache/swim/precision.json``);
* other devices: ``float32``.

``SWIM_PRECISION=float32|bfloat16`` forces what ``auto`` resolves to (explicit values stay as given).

What float32 runs on, on a CPU: :func:`float32_gemm` picks the kernel of float32 linear layers
(:mod:`swim.nn.linear`), ``aten`` (torch's default: MKL's SGEMM on x86) or ``onednn``. MKL takes its AVX2 code
on AMD CPUs, those with AVX-512 too, where oneDNN's AVX-512 GEMMs measured 2.2x faster (docs/precision.md);
so a second timed probe (256 x 1024 -> 1024, cached beside the first) picks ``onednn`` where it measures at
least :data:`GEMM_MIN_SPEEDUP` x faster. ``SWIM_FLOAT32_GEMM=aten|onednn`` forces it. Every CPU record of
:func:`choice` names the kernel.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Literal

import torch
import torch.nn.functional as F

from swim import machine
from swim.atomic import atomic_write_text
from swim.errors import UserError

Precision = Literal["auto", "float32", "bfloat16"]
PRECISIONS: tuple[str, ...] = ("auto", "float32", "bfloat16")
#: old spellings, read as the canonical names
ALIASES = {"fp32": "float32", "bf16": "bfloat16"}
CHOOSE = "choose auto, float32 or bfloat16"
#: environment variables: force ``auto``'s resolution; where the probe's cache lives
ENV, CACHE_ENV = "SWIM_PRECISION", "SWIM_PRECISION_CACHE"
#: how much faster the probe must measure bf16 than float32 for ``auto`` to pick it on a CPU
MIN_SPEEDUP = 1.2
#: side of the probe's square matmuls and timed repeats: ~0.2 s in all where bf16 is emulated
PROBE_SIZE, PROBE_REPEATS = 256, 3

#: the float32 GEMM kernels, the variable that forces one, and how much faster the probe must measure oneDNN
#: for it to be picked: between the 1.10-1.24x its probe measured where both kernels run AVX2 code and the
#: 2.2-2.4x where oneDNN runs AVX-512 (a Zen 5, oneDNN capped at AVX2 and not), well clear of both, so that
#: machines of one kind do not choose differently
GEMM_KERNELS: tuple[str, ...] = ("aten", "onednn")
GEMM_ENV, GEMM_MIN_SPEEDUP, GEMM_PROBE_SHAPE = "SWIM_FLOAT32_GEMM", 1.5, (256, 1024, 1024)

_NATIVE_FLAGS = ("amx_bf16", "avx512_bf16", "bf16")
_auto: dict[str, dict[str, Any]] = {}  # device type -> the resolution of auto (this process)
_gemm: dict[str, Any] = {}  # the float32 GEMM kernel's resolution (this process)


def canonical(precision: str, what: str = "precision") -> str:
    """``precision`` as one of :data:`PRECISIONS` (aliases mapped); ValueError naming ``what`` otherwise."""
    name = ALIASES.get(precision, precision) if isinstance(precision, str) else precision
    if name not in PRECISIONS:
        raise UserError(f"{what} = {precision!r}: {CHOOSE}")
    return name


def resolve(precision: str, device: torch.device | str = "cpu") -> str:
    """``float32`` or ``bfloat16``: ``precision`` itself, or what ``auto`` means on ``device``'s type."""
    return choice(precision, device)["resolved"]


def choice(precision: str, device: torch.device | str = "cpu") -> dict[str, Any]:
    """The record of a resolution: ``{"requested", "resolved", "device", "reason", "probe"}`` (JSON-able), and on a
    CPU ``"float32_gemm"``, the kernel of float32 linear layers (:func:`float32_gemm`)."""
    requested = canonical(precision)
    kind = torch.device(device).type
    gemm = {"float32_gemm": gemm_kernel()} if kind == "cpu" else {}
    if requested != "auto":
        return {"requested": requested, "resolved": requested, "device": kind, "reason": "explicit", "probe": None, **gemm}
    forced = os.environ.get(ENV, "auto").strip() or "auto"
    if canonical(forced, ENV) != "auto":
        return {"requested": "auto", "resolved": canonical(forced), "device": kind, "reason": f"forced by {ENV}",
                "probe": None, **gemm}
    if kind not in _auto:
        _auto[kind] = _resolve_auto(kind)
    return {"requested": "auto", "device": kind, **_auto[kind], **gemm}


def clear_cache() -> None:
    """Forget this process's resolutions of ``auto`` and of the GEMM kernel (the next use resolves again; the
    probes' file stays)."""
    _auto.clear()
    _gemm.clear()


def _resolve_auto(kind: str) -> dict[str, Any]:
    if kind == "cuda":
        ok = bool(torch.cuda.is_bf16_supported())
        return {"resolved": "bfloat16" if ok else "float32", "probe": None,
                "reason": f"torch.cuda.is_bf16_supported() is {ok}"}
    if kind != "cpu":
        return {"resolved": "float32", "probe": None, "reason": f"no bf16 check for {kind} devices"}
    native, why = native_bf16()
    probe = cpu_probe()
    if not native:
        return {"resolved": "float32", "probe": probe, "reason": f"{why}: bf16 matmuls are emulated"}
    if probe["speedup"] < MIN_SPEEDUP:
        return {"resolved": "float32", "probe": probe,
                "reason": f"{why}, but the probe measured bf16 at {probe['speedup']:.2f}x float32 (< {MIN_SPEEDUP}x)"}
    return {"resolved": "bfloat16", "probe": probe, "reason": f"{why} and the probe measured bf16 at {probe['speedup']:.2f}x float32"}


def native_bf16() -> tuple[bool, str]:
    """Whether the CPU has bf16 instructions, and why (the flags found, or their absence)."""
    found = [f for f in _NATIVE_FLAGS if f in machine.cpu_flags()]
    if found:
        return True, "CPU flags " + ", ".join(found)
    return False, f"no native bf16 (none of {', '.join(_NATIVE_FLAGS)}; torch CPU capability {machine.cpu_capability()})"


def probe_timings(size: int = PROBE_SIZE, repeats: int = PROBE_REPEATS) -> dict[str, float]:
    """Best-of-``repeats`` seconds of one ``size`` x ``size`` matmul in each dtype (after a warm-up each).

    Uses its own generator, so the global RNG (and with it a seeded run) is untouched."""
    gen = torch.Generator().manual_seed(0)
    out = {}
    for name, dtype in (("float32", torch.float32), ("bfloat16", torch.bfloat16)):
        a, b = (torch.randn(size, size, generator=gen).to(dtype) for _ in range(2))
        out[f"{name}_s"] = _best(lambda: torch.matmul(a, b), repeats)
    return out


def _best(fn: Callable[[], object], repeats: int) -> float:
    """Best-of-``repeats`` seconds of ``fn()`` after one warm-up call, without autograd."""
    with torch.inference_mode():
        fn()
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - start)
    return best


def cache_path() -> Path:
    """The probe's cache file (see the module docstring)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "swim" / "precision.json"


def cpu_probe() -> dict[str, Any]:
    """The bf16 probe's result for this machine (``float32_s``, ``bfloat16_s``, ``speedup``): from the cache
    file, else measured now and written there."""
    return _cached_probe("", ("float32_s", "bfloat16_s"), lambda: probe_timings(), size=PROBE_SIZE)


def _cached_probe(prefix: str, fields: tuple[str, str], measure: Callable[[], dict[str, float]], **about: Any) -> dict[str, Any]:
    """The cache file's entry ``prefix`` + this machine (CPU, torch's capability, torch's version) if it holds
    positive ``fields`` (slow, fast), else ``measure()``'s timings, written there with ``about``; ``speedup``
    is slow / fast, ``cached`` whether it came from the file.

    A corrupt or unreadable cache is ignored (and rewritten); an unwritable one only costs the next process
    another probe."""
    key = f"{prefix}{machine.cpu_name()} | {machine.cpu_capability()} | torch {torch.__version__}"
    slow, fast = fields
    path = cache_path()
    entries = _read_entries(path)
    entry = entries.get(key)
    if isinstance(entry, dict) and all(isinstance(entry.get(k), (int, float)) and entry[k] > 0 for k in fields):
        return {**entry, "speedup": entry[slow] / entry[fast], "key": key, "cached": True}
    times = measure()
    entry = {**times, "speedup": times[slow] / times[fast], **about, "threads": torch.get_num_threads()}
    try:
        atomic_write_text(path, json.dumps({"entries": {**entries, key: entry}}, indent=2, sort_keys=True) + "\n")
    except OSError:
        pass
    return {**entry, "key": key, "cached": False}


def _read_entries(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    entries = data.get("entries") if isinstance(data, dict) else None
    return entries if isinstance(entries, dict) else {}


def dtype(precision: str, device: torch.device | str = "cpu") -> torch.dtype:
    """The compute dtype ``precision`` resolves to on ``device``."""
    return torch.bfloat16 if resolve(precision, device) == "bfloat16" else torch.float32


def autocast(precision: str, device: torch.device | str = "cpu") -> contextlib.AbstractContextManager:
    """bf16 autocast on ``device``'s type where ``precision`` resolves to bfloat16, a no-op for float32."""
    if dtype(precision, device) == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast(device_type=torch.device(device).type, dtype=torch.bfloat16)


# --- the float32 GEMM kernel ---------------------------------------------------------------------------
def gemm_kernel() -> str:
    """``aten`` or ``onednn``: the kernel of float32 linear layers on the CPU (:func:`float32_gemm`)."""
    if not _gemm:
        _gemm.update(_resolve_gemm())
    return _gemm["kernel"]


def float32_gemm() -> dict[str, Any]:
    """The record of the float32 GEMM kernel's resolution, once per process: ``{"kernel", "reason", "probe"}``."""
    gemm_kernel()
    return dict(_gemm)


def _resolve_gemm() -> dict[str, Any]:
    forced = os.environ.get(GEMM_ENV, "auto").strip() or "auto"
    if forced not in ("auto", *GEMM_KERNELS):
        raise UserError(f"{GEMM_ENV} = {forced!r}: choose auto, aten or onednn")
    if forced == "aten":
        return {"kernel": "aten", "reason": f"forced by {GEMM_ENV}", "probe": None}
    available, why = onednn_linear()
    if forced == "onednn" and not available:
        raise UserError(f"{GEMM_ENV} = onednn, but {why}: unset it, or set it to aten")
    if forced == "onednn":
        return {"kernel": "onednn", "reason": f"forced by {GEMM_ENV}", "probe": None}
    if not available:
        return {"kernel": "aten", "reason": why, "probe": None}
    probe = gemm_probe()
    measured = f"the probe measured oneDNN's float32 GEMM at {probe['speedup']:.2f}x aten's"
    if probe["speedup"] < GEMM_MIN_SPEEDUP:
        return {"kernel": "aten", "reason": f"{measured} (< {GEMM_MIN_SPEEDUP}x)", "probe": probe}
    return {"kernel": "onednn", "reason": measured, "probe": probe}


def onednn_linear() -> tuple[bool, str]:
    """Whether torch's oneDNN linear (``torch.ops.mkldnn._linear_pointwise``) runs here, and why not."""
    if not torch.backends.mkldnn.is_available():
        return False, "this torch build has no oneDNN (torch.backends.mkldnn.is_available() is False)"
    try:
        x = torch.ones(2, 3)
        ok = torch.allclose(torch.ops.mkldnn._linear_pointwise(x, x, None, "none", [], ""), x @ x.T)
    except (AttributeError, RuntimeError) as exc:
        return False, f"oneDNN's linear failed here ({type(exc).__name__}: {exc})"
    return (True, "") if ok else (False, "oneDNN's linear gave a wrong product here")


def gemm_probe() -> dict[str, Any]:
    """The GEMM probe's result for this machine (``aten_s``, ``onednn_s``, ``speedup``), cached as the bf16 probe's."""
    return _cached_probe("float32 gemm | ", ("aten_s", "onednn_s"), lambda: gemm_probe_timings(),
                         shape=list(GEMM_PROBE_SHAPE))


def gemm_probe_timings(shape: tuple[int, int, int] = GEMM_PROBE_SHAPE, repeats: int = PROBE_REPEATS) -> dict[str, float]:
    """Best-of-``repeats`` seconds of one float32 linear (rows, in, out) = ``shape`` on each kernel."""
    m, k, n = shape
    gen = torch.Generator().manual_seed(0)
    x, w = torch.randn(m, k, generator=gen), torch.randn(n, k, generator=gen)
    return {"aten_s": _best(lambda: F.linear(x, w), repeats),
            "onednn_s": _best(lambda: torch.ops.mkldnn._linear_pointwise(x, w, None, "none", [], ""), repeats)}
