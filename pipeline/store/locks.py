"""Advisory file locks under `artifacts/.locks/`: one run of a stage at a time, and readers of an input
artifact shared against its writer's exclusive commit."""

from __future__ import annotations

import os
from pathlib import Path

LOCK_DIR = ".locks"  # under artifacts/: lock files, never artifacts (kept, so no unlink race on their inodes)


def _lock_path(root: Path, name: str) -> Path:
    d = Path(root) / LOCK_DIR
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{name.replace('/', '%').replace('@', '-')}.lock"


class FileLock:
    """An flock(2) on a lock file under artifacts/.locks: released when closed or when the process dies
    (SIGKILL included), so a dead run never leaves a stale lock behind."""

    def __init__(self, root: Path, name: str) -> None:
        self.path = _lock_path(root, name)
        self._fd: int | None = None

    def acquire(self, exclusive: bool, blocking: bool) -> bool:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        flags = (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | (0 if blocking else fcntl.LOCK_NB)
        try:
            fcntl.flock(fd, flags)
        except BlockingIOError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def holder(self) -> str:
        """What the holder wrote into the file (its pid and stage), for the message of a refused run."""
        try:
            return self.path.read_text()[:200].strip() or "unknown"
        except OSError:
            return "unknown"

    def write_holder(self, text: str) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, text.encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def artifact_lock(artifacts_root: Path, target: Path) -> FileLock:
    """The lock of one artifact path: readers hold it shared for a whole run, a commit takes it exclusive."""
    try:
        rel = Path(target).resolve().relative_to(Path(artifacts_root).resolve())
    except ValueError:
        rel = Path(Path(target).name)
    return FileLock(artifacts_root, f"artifact-{rel.as_posix()}")
