"""dvc repro and `scf run --jobs 2` in a scratch git repo: run, then cache, then rerun exactly what a param change
invalidates, and write the same dvc.lock."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.registry import STAGES
from tests.conftest import REPO, write_params

DVC = str(Path(sys.executable).parent / "dvc")
# the full CLI by module: an environment installed before commands/ existed has a `scf` script of the engine only
SCF = [sys.executable, "-m", "commands.cli"]
# the tiny world, and a short diagnose search (what reruns is under test here, not the search)
BASE = ({"measure": {"world": "tiny"}}, {"diagnose": {"max_steps": 1, "max_evals": 10, "bootstrap": 100}})


def _sh(cmd: list[str], cwd: Path) -> str:
    env = dict(
        os.environ,
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        DVC_NO_ANALYTICS="1",
        SCF_DASK_ADDRESS="sync",
        GIT_AUTHOR_NAME="t",
        GIT_AUTHOR_EMAIL="t@t",
        GIT_COMMITTER_NAME="t",
        GIT_COMMITTER_EMAIL="t@t",
    )
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    assert res.returncode == 0, f"{cmd}: {res.stdout}\n{res.stderr}"
    return res.stdout + res.stderr


@pytest.fixture
def scratch_repo(tmp_path: Path) -> Path:
    repo = tmp_path / "repo"
    repo.mkdir()
    for pkg in ("pipeline", "schemas", "stages", "physics", "learning", "commands", "report", "worlds"):
        if (REPO / pkg).exists():
            shutil.copytree(REPO / pkg, repo / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "dvc.yaml", repo / "dvc.yaml")
    shutil.copy(REPO / "loop.json", repo / "loop.json")
    write_params(repo / "params.yaml", *BASE)
    _sh(["git", "init", "-q"], repo)
    _sh([DVC, "init", "-q"], repo)
    _sh([DVC, "config", "core.analytics", "false"], repo)
    return repo


def _ran(out: str) -> set[str]:
    return set(re.findall(r"Running stage '([a-z@-]+)'", out))


# every data stage; train@*, evaluate and report have their own stage tests and run in `make demo`
TARGETS = [s.name for s in STAGES if not s.variants and not s.every_variant]


def test_repro_caches_and_reruns_only_what_changed(scratch_repo: Path) -> None:
    """Through `scf run --jobs 2` (stages side by side, each committed to dvc.lock as it ends) and through
    `dvc repro`: the same stages run, DVC then finds nothing to do, and the lock is the same bytes."""
    only = [arg for t in TARGETS for arg in ("--stage", t)]
    out = _sh([*SCF, "run", "--jobs", "2", *only], scratch_repo)
    assert _ran(out) == set(TARGETS)
    assert re.search(r"done 'label-force' in [0-9.]+ s", out)
    assert (scratch_repo / "artifacts" / "tools.zarr" / "zarr.json").is_file()
    base_lock = (scratch_repo / "dvc.lock").read_text()

    assert _ran(_sh([DVC, "repro", *TARGETS], scratch_repo)) == set()
    assert json.loads(_sh([DVC, "status", "--json", *TARGETS], scratch_repo)) == {}
    assert _ran(_sh([*SCF, "run", "--jobs", "2", *only], scratch_repo)) == set()

    # closing the diagnose loop: an effect switched on from the diagnosis reruns the sensor response (sim and
    # replay) and the diagnosis, never pybullet, the tools or the labels
    params = scratch_repo / "params.yaml"
    _sh(["git", "add", "dvc.lock", "dvc.yaml", "params.yaml"], scratch_repo)
    _sh(["git", "commit", "-qm", "base model"], scratch_repo)
    # a step of the loop as a DVC experiment: the replay's drift fit reruns replay and diagnose only, and
    # `dvc metrics diff` compares the experiment's diagnosis with the commit's
    out = _sh([DVC, "exp", "run", "-n", "drift", "-S", "replay.in_hand_drift=true", "diagnose"], scratch_repo)
    assert _ran(out) == {"replay", "diagnose"}
    diff, _ = json.JSONDecoder().raw_decode(_sh([DVC, "metrics", "diff", "HEAD", "drift", "--json"], scratch_repo))
    rmse = diff["artifacts/diagnose/metrics.json"]["heldout_rmse"]
    assert rmse["old"] != rmse["new"]
    assert "drift" in _sh([DVC, "exp", "show", "--csv"], scratch_repo)
    _sh(["git", "checkout", "params.yaml"], scratch_repo)
    _sh([*SCF, "effects", "add", "viscoelastic", "--from", "artifacts/diagnose/diagnose.json"], scratch_repo)
    out = _sh([*SCF, "run", "--jobs", "2", *only], scratch_repo)
    assert _ran(out) == {"tactile", "replay", "diagnose"}
    # the history finds the committed diagnosis in the DVC cache beside the workspace's
    history = json.loads(_sh([*SCF, "diagnose", "history", "--json"], scratch_repo))
    assert [h["label"] for h in history if h["label"] != "experiment drift"] == ["workspace", "base model"]
    assert "experiment drift" in [h["label"] for h in history]  # the experiment's diagnosis, from its own dvc.lock
    assert history[0]["model"] == ["viscoelastic"] and history[1]["model"] == []
    assert history[0]["heldout_rmse"] < history[1]["heldout_rmse"]
    effect = {"sensor": {"effects": [{"name": "viscoelastic", "params": {"g": 0.4}}]}}
    # back to the base model through dvc repro itself (run-cache off, so it runs): its lock is the parallel run's
    _sh(["git", "checkout", "params.yaml"], scratch_repo)
    out = _sh([DVC, "repro", "--no-run-cache", *TARGETS], scratch_repo)
    assert _ran(out) == {"tactile", "replay", "diagnose"}
    assert (scratch_repo / "dvc.lock").read_text() == base_lock
    # a tool parameter invalidates what is downstream of tools: reproducing simulate reruns both
    write_params(params, *BASE, effect, {"tools": {"dense_samples": 3000}})
    out = _sh([DVC, "repro", "simulate"], scratch_repo)
    assert _ran(out) == {"tools", "simulate"}
    status = _sh([DVC, "status", "tactile", "label-prob", "label-force"], scratch_repo)
    assert all(f"{s}:" in status for s in ("tactile", "label-prob", "label-force"))  # stale, not yet rerun
