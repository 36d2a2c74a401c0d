"""Worker pools die with their parent: SIGKILL of the main process leaves no worker behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.conftest import REPO

SCRIPT = textwrap.dedent("""
    import os, sys, time
    sys.path.insert(0, {repo!r})
    from pipeline.runtime import iter_items, map_items

    def work(i):
        with open({pids!r}, "a") as fh:
            fh.write(f"{{os.getpid()}}\\n")
        time.sleep(120)  # far longer than the test: a worker still alive later is an orphan
        return i

    if __name__ == "__main__":  # spawned workers import this module again
        if {mode!r} == "iter":
            list(iter_items(work, range(8), label="x", total=8))
        else:
            map_items(work, list(range(8)), label="x")
""")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "State:\tZ" not in state  # a zombie waiting for a reaper has already died


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("mode", ["iter", "map"])
def test_sigkill_of_the_main_process_leaves_no_worker(tmp_path: Path, mode: str) -> None:
    pids = tmp_path / "pids"
    script = tmp_path / "main.py"
    script.write_text(SCRIPT.format(repo=str(REPO), pids=str(pids), mode=mode))
    env = {k: v for k, v in os.environ.items() if k != "SCF_DASK_ADDRESS"}  # the local process pool
    main = subprocess.Popen(
        [sys.executable, str(script)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and (not pids.exists() or len(pids.read_text().split()) < 1):
            assert main.poll() is None, "the main process ended before its workers started"
            time.sleep(0.2)
        workers = [int(p) for p in pids.read_text().split()]
        assert workers and all(p != main.pid for p in workers)
    finally:
        main.send_signal(signal.SIGKILL)
        main.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    survivors = [p for p in workers if _alive(p)]
    for p in survivors:  # clean up before failing, so a broken build does not leak sleepers
        os.kill(p, signal.SIGKILL)
    assert not survivors, f"workers {survivors} outlived their parent"
