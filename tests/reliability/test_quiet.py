"""Quiet workers: no pybullet banner (or other C-library chatter) between progress bars, in any scheduler."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.conftest import REPO

SCRIPT = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {repo!r})

    def connect(i):
        import physics.simulation as simulation  # the banner comes with the import, in every fresh worker
        return i

    if __name__ == "__main__":
        from pipeline.runtime import iter_items, map_items
        if {mode!r} == "distributed":
            from distributed import LocalCluster
            cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
            os.environ["SCF_DASK_ADDRESS"] = cluster.scheduler_address
        first = map_items(connect, [0, 1], label="map") if {both!r} else [0, 1]
        print(first, list(iter_items(connect, [0, 1], label="iter", total=2)))
""")

BANNER = "pybullet build time"


def _run(tmp_path: Path, mode: str, both: bool = True) -> str:
    script = tmp_path / "main.py"
    script.write_text(SCRIPT.format(repo=str(REPO), mode=mode, both=both))
    env = {k: v for k, v in os.environ.items() if k != "SCF_DASK_ADDRESS"}
    res = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout + res.stderr


def test_a_bare_import_does_print_the_banner(tmp_path: Path) -> None:
    # the premise: pybullet itself prints it (to stderr, from C), so the silence below is the code's doing
    res = subprocess.run([sys.executable, "-c", "import pybullet"], capture_output=True, text=True, timeout=120)
    assert BANNER in res.stdout + res.stderr


def test_local_process_workers_are_quiet(tmp_path: Path) -> None:
    out = _run(tmp_path, "processes", both=False)  # iter_items' pool; map_items' dask pool in the slow set
    assert "[0, 1] [0, 1]" in out
    assert BANNER not in out, out


@pytest.mark.slow
def test_both_local_pools_are_quiet(tmp_path: Path) -> None:
    out = _run(tmp_path, "processes")
    assert "[0, 1] [0, 1]" in out
    assert BANNER not in out, out


@pytest.mark.slow
def test_distributed_workers_are_quiet(tmp_path: Path) -> None:
    out = _run(tmp_path, "distributed")
    assert "[0, 1] [0, 1]" in out
    assert BANNER not in out, out
