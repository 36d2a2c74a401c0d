"""Keep freed heap memory in the process instead of handing it back to the OS (glibc only).

glibc serves every allocation above 32 MiB with its own mmap and unmaps it on free. A training step
allocates and frees its activations (64-130 MiB each at batch 32) every step, so each step page-faults
all of them in again, zero-filled by the kernel: at batch 32 that was a quarter of the step, and half of
the grouping-index computation (docs/decisions.md #34). Serving them from the heap and never trimming it
reuses the same pages; the process then holds its peak footprint until it exits, which a stage process
does when its work is done. This is what the allocators PyTorch's CPU guide recommends (jemalloc,
tcmalloc) buy, without preloading a library.
"""

from __future__ import annotations

import ctypes
import functools
import sys

#: mallopt parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
#: free memory at the top of the heap beyond which glibc trims it (the largest value mallopt takes)
NEVER_TRIM = 2**31 - 1


@functools.cache
def retain_freed_memory() -> bool:
    """Serve large blocks from the heap and keep it untrimmed; True where it took effect (glibc).

    Idempotent; a no-op elsewhere (macOS, musl), where the allocator is left as it is.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, NEVER_TRIM))
