"""swim.nn.memory: with freed memory retained, big tensors come from malloc's heap, not fresh mmaps."""

import subprocess
import sys
import textwrap

import pytest

PROBE = textwrap.dedent("""
    import ctypes, sys
    import torch
    from swim.nn.memory import retain_freed_memory

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = MallInfo2
    if sys.argv[1] == "retain":
        assert retain_freed_memory() and retain_freed_memory()  # idempotent
    before = libc.mallinfo2().hblkhd
    x = torch.ones(16 << 20)  # 64 MiB: above glibc's largest adaptive mmap threshold (32 MiB)
    print(libc.mallinfo2().hblkhd - before)
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_retained_memory_serves_big_tensors_from_the_heap():
    def mapped(mode: str) -> int:
        out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True)
        return int(out.stdout.strip())

    assert mapped("system") >= 64 << 20  # the default: a fresh mapping per big tensor
    assert mapped("retain") == 0


def test_peak_memory_is_the_block_s_own():
    """A block that allocates and frees 400 MB peaks at least that much above a block that does nothing, after it."""
    import numpy as np

    from swim.machine import PeakMemory

    with PeakMemory() as idle:
        pass
    with PeakMemory() as busy:
        a = np.ones(50_000_000)  # 400 MB, touched
        del a
    assert busy.peak - idle.peak > 350e6
    if busy.own:  # Linux: the high-water mark was reset, so a quiet block after it reads low again
        with PeakMemory() as after:
            pass
        assert after.peak < busy.peak - 350e6
