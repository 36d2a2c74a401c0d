"""pipeline/memory.py: after retain_freed_memory, large blocks come from the heap and stay there when freed."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# a fresh interpreter each: the setting is process-wide and this test must see both sides of it.
# mallinfo2 (glibc >= 2.33): bytes in mmapped blocks (hblkhd) and in the heap (arena), while a 64 MiB block
# (above glibc's largest mmap threshold, 32 MiB) is held, then after it is freed
_INFO = """
import ctypes, json, sys
import numpy as np
from pipeline.memory import retain_freed_memory

class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = Info
if sys.argv[1] == "retain":
    assert retain_freed_memory()
a = np.ones(64 * 2**20 // 8)
held = libc.mallinfo2()
del a
freed = libc.mallinfo2()
print(json.dumps({"held_mmapped": held.hblkhd, "freed_heap": freed.arena}))
"""

MIB = 2**20


def _info(mode: str) -> dict[str, int]:
    out = subprocess.run([sys.executable, "-c", _INFO, mode], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _has_mallinfo2() -> bool:
    import ctypes

    try:
        return hasattr(ctypes.CDLL("libc.so.6"), "mallinfo2")
    except OSError:
        return False


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or not _has_mallinfo2(), reason="glibc >= 2.33 (mallopt, mallinfo2)"
)
def test_a_large_block_comes_from_the_heap_and_stays_there() -> None:
    default, retained = _info("default"), _info("retain")
    # glibc's default: the block is an mmap of its own, unmapped on free (the next one is faulted in again)
    assert default["held_mmapped"] >= 64 * MIB and default["freed_heap"] < 64 * MIB
    # retained: from the heap, which keeps the pages after the free
    assert retained["held_mmapped"] < MIB and retained["freed_heap"] >= 64 * MIB


def test_idempotent() -> None:
    from pipeline.memory import retain_freed_memory

    assert retain_freed_memory() == retain_freed_memory()
