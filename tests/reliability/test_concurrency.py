"""One run of a stage at a time, and a run's inputs never change under it."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from commands.cli import app
from pipeline.context import StageContext
from pipeline.params import load_params
from pipeline.registry import get_stage
from pipeline.store import ArtifactWriter, FileLock, Staging, artifact_lock, content_hash
from schemas.measurement import CALIBRATION
from tests.conftest import REPO
from tests.reliability.recording import make_recording

runner = CliRunner()


def _calibration(path: Path, scale: float) -> None:
    rec = make_recording()
    w = ArtifactWriter(path, CALIBRATION)
    for k, v in rec.calibration.items():
        w.write(k, v * scale if k == "markers" else v)
    w.set_attrs(**rec.calibration_attrs)
    w.finalize({"stage": "test"})


def test_a_second_run_of_a_stage_is_refused_naming_the_holder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "params.yaml").write_text("{}")
    (tmp_path / "artifacts").mkdir()
    # the holder is another process, as in two `scf run stage tools` at once
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import sys, time; sys.path.insert(0, {!r})\n"
                "from pipeline.store import FileLock\n"
                "lock = FileLock({!r}, 'stage-tools'); assert lock.acquire(True, False)\n"
                "lock.write_holder('pid 4242, stage tools'); print('held', flush=True); time.sleep(60)"
            ).format(str(REPO), str(tmp_path / "artifacts")),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        monkeypatch.chdir(tmp_path)
        res = runner.invoke(app, ["run", "stage", "tools"])
        assert res.exit_code == 2, res.output
        assert "stage tools: expected no other run of it, found one running (pid 4242, stage tools" in res.output
        assert not (tmp_path / "artifacts/tools.zarr").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder's death frees the lock (flock dies with its process): the next run goes ahead
    lock = FileLock(tmp_path / "artifacts", "stage-tools")
    assert lock.acquire(exclusive=True, blocking=False)
    lock.release()


def test_a_commit_waits_for_the_runs_that_read_its_target(tmp_path: Path) -> None:
    root = tmp_path / "artifacts"
    root.mkdir()
    target = root / "real" / "calibration.zarr"
    target.parent.mkdir()
    _calibration(target, 1.0)
    old = content_hash(target)
    reader = artifact_lock(root, target)
    assert reader.acquire(exclusive=False, blocking=True)
    staging = Staging(root, "measure")
    _calibration(staging.path_for(target), 2.0)
    done = threading.Event()
    t = threading.Thread(target=lambda: (staging.commit(), done.set()))
    t.start()
    time.sleep(0.5)
    assert not done.is_set() and content_hash(target) == old, "a commit landed under a running reader"
    reader.release()
    t.join(10)
    assert done.is_set() and content_hash(target) != old


def test_a_running_stage_reads_one_version_and_its_provenance_names_it(tmp_path: Path) -> None:
    """A stage pins what it reads: the upstream commit that lands meanwhile waits for the run to end."""
    root = tmp_path
    (root / "artifacts/real").mkdir(parents=True)
    target = root / "artifacts/real/calibration.zarr"
    _calibration(target, 1.0)
    (root / "params.yaml").write_text("{}")
    stage = get_stage("calibrate")
    ctx = StageContext(
        stage=stage,
        params=load_params(root / "params.yaml"),
        params_path=root / "params.yaml",
        root=root,
        staging=Staging(root / "artifacts", "calibrate"),
    )
    first = ctx.read("calibration_recording").numpy("markers")
    upstream = Staging(root / "artifacts", "measure")
    _calibration(upstream.path_for(target), 2.0)
    t = threading.Thread(target=upstream.commit)
    t.start()
    time.sleep(0.5)
    again = ctx.read("calibration_recording").numpy("markers")  # later reads of the run: the same version
    np.testing.assert_array_equal(first, again)
    assert ctx.inputs_seen["calibration_recording"]["hash"] == content_hash(target)
    ctx.unpin()
    ctx.staging.discard()
    t.join(10)
    assert not t.is_alive()
    assert ctx.inputs_seen["calibration_recording"]["hash"] != content_hash(target)  # the new version landed after


def test_show_on_malformed_metadata_is_one_error_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name, body in (("bad.zarr", b'{"zarr_format": 3, '), ("binary.zarr", bytes(range(256)))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "zarr.json").write_bytes(body)
        res = runner.invoke(app, ["show", name])
        assert res.exit_code == 2 and "Traceback" not in res.output, res.output
        assert res.output.startswith("error:") and f"{name}: expected readable zarr v3 metadata" in res.output
