"""`scf diagnose history`: held-out RMSE and accepted effects across commits and DVC experiments.

Every commit and every experiment ref (`refs/exps/...`, where `dvc exp run` keeps its runs) holds a
dvc.lock naming the md5 of the diagnose.json it produced; the file itself is in the DVC cache. So the
history needs no bookkeeping of its own and covers anything `dvc repro` or `dvc exp run` ever ran here.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML

DIAGNOSIS = "artifacts/diagnose/diagnose.json"


@dataclass(frozen=True)
class Entry:
    label: str  # "workspace", a commit's subject, or an experiment's name
    rev: str  # short hash ("" for the workspace)
    md5: str
    heldout_rmse: float
    noise_floor: float
    model: tuple[str, ...]
    accepted: tuple[str, ...]
    unexplained: bool


def _git(root: Path, *args: str) -> str | None:
    try:
        res = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=False)
    except FileNotFoundError:
        return None
    return res.stdout if res.returncode == 0 else None


def _lock_md5(text: str) -> str | None:
    """md5 of diagnose.json in a dvc.lock's `diagnose` stage, if it ran."""
    lock = YAML(typ="safe").load(text) or {}
    stage = (lock.get("stages") or {}).get("diagnose") or {}
    for out in stage.get("outs") or []:
        if out.get("path") == DIAGNOSIS:
            return str(out.get("md5"))
    return None


def _cached(root: Path, md5: str) -> dict[str, Any] | None:
    path = root / ".dvc" / "cache" / "files" / "md5" / md5[:2] / md5[2:]
    return json.loads(path.read_text()) if path.is_file() else None


def _entry(label: str, rev: str, md5: str, doc: dict[str, Any]) -> Entry:
    h = doc["heldout_rmse"]
    return Entry(
        label,
        rev,
        md5,
        float(h["model"]),
        float(h["noise_floor"]),
        tuple(e["name"] for e in doc.get("model", [])),
        tuple(doc.get("accepted", [])),
        bool(doc.get("unexplained", {}).get("flag", False)),
    )


def _revisions(root: Path, limit: int) -> list[tuple[str, str]]:
    """(label, rev) of the commits (newest first) and of the experiment refs."""
    revs = []
    log = _git(root, "log", f"-n{limit}", "--format=%h%x09%s") or ""
    revs += [tuple(line.split("\t", 1)) for line in log.splitlines() if "\t" in line]
    refs = _git(root, "for-each-ref", "--format=%(objectname:short)%09%(refname)", "refs/exps") or ""
    revs += [
        (h, f"experiment {ref.rsplit('/', 1)[-1]}") for h, ref in (line.split("\t", 1) for line in refs.splitlines())
    ]
    return [(label, rev) for rev, label in revs]


def history(root: Path, limit: int = 50) -> list[Entry]:
    """The workspace first, then commits and experiments whose diagnosis is in the cache (duplicates dropped)."""
    out: list[Entry] = []
    seen: set[str] = set()
    ws = root / DIAGNOSIS
    if ws.is_file():
        md5 = hashlib.md5(ws.read_bytes()).hexdigest()  # what DVC's cache names the file by
        out.append(_entry("workspace", "", md5, json.loads(ws.read_text())))
        seen.add(md5)
    for label, rev in _revisions(root, limit):
        text = _git(root, "show", f"{rev}:dvc.lock")
        md5 = _lock_md5(text) if text else None
        if not md5 or md5 in seen:
            continue
        doc = _cached(root, md5)
        if doc is not None:
            out.append(_entry(label, rev, md5, doc))
            seen.add(md5)
    return out
