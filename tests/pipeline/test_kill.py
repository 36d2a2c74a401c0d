"""SIGKILL during `scf run stage tools` leaves the previous artifact (or none), never a partial one."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from pipeline.store import content_hash
from tests.conftest import write_params

CMD = [sys.executable, "-m", "commands.cli", "run", "stage", "tools"]
ENV = dict(os.environ, SCF_DASK_ADDRESS="sync")


def _run(workdir: Path) -> str:
    assert subprocess.run(CMD, cwd=workdir, env=ENV, capture_output=True).returncode == 0
    return content_hash(workdir / "artifacts" / "tools.zarr")


def _kill_after_staging_starts(workdir: Path, delay: float) -> bool:
    """Start the stage, SIGKILL it `delay` s after its staging dir appears; False if it finished first."""
    proc = subprocess.Popen(CMD, cwd=workdir, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not list((workdir / "artifacts").glob(".tmp-tools-*")):
        if proc.poll() is not None or time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    time.sleep(delay)
    killed = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return killed


def test_sigkill_leaves_previous_or_none_never_partial(workdir: Path, tmp_path: Path) -> None:
    # reference hashes of complete runs with seed 7 and seed 9
    ref = tmp_path / "ref"
    ref.mkdir()
    shutil.copy(workdir / "params.yaml", ref / "params.yaml")
    good7 = _run(ref)
    write_params(ref / "params.yaml", {"seed": 9})
    shutil.rmtree(ref / "artifacts")
    good9 = _run(ref)

    target = workdir / "artifacts" / "tools.zarr"
    assert _kill_after_staging_starts(workdir, 0.0)
    assert not target.exists()

    assert _run(workdir) == good7
    assert not list((workdir / "artifacts").glob(".tmp-*")), "the rerun cleaned the dead run's staging dir"

    write_params(workdir / "params.yaml", {"seed": 9})
    kills = 0
    for delay in (0.0, 0.02, 0.05, 0.1, 0.2, 0.4):
        kills += _kill_after_staging_starts(workdir, delay)
        # whatever the moment of the kill: the old complete artifact, or the new complete one
        assert content_hash(target) in {good7, good9}
    assert kills >= 1
    assert _run(workdir) == good9
