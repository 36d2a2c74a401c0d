"""The commit a record names: HEAD, marked +dirty where the code differs, not where a run's own files do."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from commands import git_state


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()


def test_a_record_names_head_and_marks_a_changed_code_file_but_not_the_runs_own(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _git(tmp_path, "init", "-q")
    for name in ("code.py", "params.yaml", "dvc.lock", "README.md"):
        (tmp_path / name).write_text("a\n")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "one")
    monkeypatch.chdir(tmp_path)
    head = _git(tmp_path, "rev-parse", "HEAD")
    assert git_state.commit() == head and git_state.commit(short=True) == _git(tmp_path, "rev-parse", "--short", "HEAD")
    for name in ("params.yaml", "dvc.lock", "README.md"):  # what `scf run --params`, DVC and the table rewrite
        (tmp_path / name).write_text("b\n")
    (tmp_path / "new.py").write_text("untracked\n")
    assert git_state.commit() == head
    (tmp_path / "code.py").write_text("b\n")
    assert git_state.commit() == head + "+dirty"


def test_outside_a_checkout_the_commit_is_unknown(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    assert git_state.commit() == "unknown"
