"""Atomic commit: a run builds its outputs under `artifacts/.tmp-<stage>-<pid>-<rand>/new/` and `commit`
moves them into place; `recover` clears a dead run's staging dir and undoes a commit a kill cut short."""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path

from pipeline.store.locks import artifact_lock

TMP_PREFIX = ".tmp-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Staging:
    """A private staging dir for one stage run: outputs are built in `new/`, then swapped into place."""

    def __init__(self, root: Path, stage: str) -> None:
        self.root = Path(root)
        self.dir = self.root / f"{TMP_PREFIX}{stage}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        (self.dir / "new").mkdir(parents=True)
        self.targets: dict[str, Path] = {}

    def path_for(self, target: Path) -> Path:
        """Where to build `target` (a path relative to the repository root)."""
        key = f"{len(self.targets)}-{Path(target).name}"
        self.targets[key] = Path(target)
        _write_atomic(self.dir / "targets.json", json.dumps({k: str(v) for k, v in self.targets.items()}))
        return self.dir / "new" / key

    def commit(self) -> None:
        """Move every output into place as one unit: all old targets aside, all new ones in, then `done`.

        A run killed before `done` is rolled back by `recover` (every target back to its old version, or
        absent if it had none), so a stage's outputs never mix two runs.
        """
        old = self.dir / "old"
        old.mkdir(exist_ok=True)
        for key, target in self.targets.items():
            if not (self.dir / "new" / key).exists():
                raise RuntimeError(f"stage declared output {target} but did not write it")
        # A running stage that reads a target holds its lock shared: the swap waits for it, so no run ever
        # reads two versions of one input (deferred, not refused: the new outputs are complete and valid).
        locks = [artifact_lock(self.root, t) for t in sorted(set(self.targets.values()))]
        try:
            for lock in locks:
                if not lock.acquire(exclusive=True, blocking=False):
                    import sys

                    print(
                        "waiting: a running stage reads "
                        f"{lock.path.name[len('artifact-') : -len('.lock')].replace('%', '/')}; "
                        "committing when it finishes",
                        file=sys.stderr,
                        flush=True,
                    )
                    lock.acquire(exclusive=True, blocking=True)
            for key, target in self.targets.items():
                if target.exists() or target.is_symlink():
                    os.replace(target, old / key)
            for key, target in self.targets.items():
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.dir / "new" / key, target)
            _write_atomic(self.dir / "done", "")
        finally:
            for lock in locks:
                lock.release()
        self.discard()

    def discard(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def _rollback(tmp: Path) -> None:
    """Undo a commit cut short: each target returns to its old version, or goes if it had none."""
    targets_file = tmp / "targets.json"
    if not targets_file.is_file() or (tmp / "done").exists() or not (tmp / "old").exists():
        return  # never started committing (nothing touched), or finished
    for key, target in json.loads(targets_file.read_text()).items():
        target, saved = Path(target), tmp / "old" / key
        if saved.exists():
            if target.exists():
                shutil.rmtree(target) if target.is_dir() else target.unlink()
            os.replace(saved, target)
        elif not (tmp / "new" / key).exists() and target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()  # moved in by the cut commit


def recover(root: Path) -> None:
    """Clean staging dirs of dead runs, rolling back a commit that was cut short."""
    root = Path(root)
    if not root.is_dir():
        return
    for tmp in sorted(root.glob(f"{TMP_PREFIX}*")):
        try:
            pid = int(tmp.name[len(TMP_PREFIX) :].rsplit("-", 2)[-2])
        except (ValueError, IndexError):
            pid = -1
        if pid > 0 and _pid_alive(pid) and pid != os.getpid():
            continue
        _rollback(tmp)
        shutil.rmtree(tmp, ignore_errors=True)
