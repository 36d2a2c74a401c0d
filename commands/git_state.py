"""The checkout a command runs in, as a record names it: HEAD's commit, marked where the code differs from it."""

from __future__ import annotations

import subprocess

#: tracked files a run itself moves (`scf run --params` writes params.yaml, DVC its lock, the loop its file, the
#: README table its README): no code change
RUN_STATE = (":!params.yaml", ":!dvc.lock", ":!loop.json", ":!README.md")


def commit(short: bool = False) -> str:
    """HEAD's commit, suffixed "+dirty" where other tracked files differ from it; "unknown" outside a git
    checkout. The config is recorded beside it where it matters (run.json's params), so params files do not count."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", *(["--short"] if short else []), "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", *RUN_STATE],
            capture_output=True,
            text=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty.stdout.strip() else "")
