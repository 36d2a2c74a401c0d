"""Silence C libraries that print to the process's stdout or stderr (pybullet), so progress bars stay readable.

pybullet writes its build banner ("pybullet build time: ...") to file descriptor 2 on import and
"argv[0]=" to descriptor 1 on every connect, from C, past Python's sys.stdout/sys.stderr; in a worker
process (local pool or dask.distributed) those land between the parent's progress bars. So both
descriptors point at /dev/null for the block; Python-level errors raised inside it still propagate
(they are printed after the descriptors are back).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _libc_fflush() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C runtime reachable: nothing buffered we could flush
        pass


def _fileno(stream: object) -> int | None:
    try:
        return int(stream.fileno())
    except (AttributeError, OSError, ValueError):  # captured streams (pytest, notebooks): no descriptor
        return None


@contextlib.contextmanager
def quiet_output() -> Iterator[None]:
    """Point file descriptors 1 and 2 at /dev/null for the block; Python-level output is flushed first."""
    fds = []
    for stream, default in ((sys.stdout, 1), (sys.stderr, 2)):
        if stream is not None:
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        fd = _fileno(stream)
        # a captured Python stream still sits on the real descriptor underneath: C writes go there
        fds.append(default if fd is None else fd)
    saved: list[tuple[int, int]] = []
    with open(os.devnull, "w") as devnull:
        try:
            for fd in dict.fromkeys(fds):
                try:
                    saved.append((fd, os.dup(fd)))
                except OSError:  # descriptor closed (a daemon): nothing prints there anyway
                    continue
                os.dup2(devnull.fileno(), fd)
            yield
        finally:
            _libc_fflush()  # C stdio buffers what it printed; drop it while the descriptors point at /dev/null
            for fd, copy in reversed(saved):
                os.dup2(copy, fd)
                os.close(copy)
