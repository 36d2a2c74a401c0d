"""Wrong labels never leave with exit 0: calibration sign and range, absurd stiffness, SOCP
overflow, implausible wrench residuals; legal edge recordings (empty and one-frame episodes) label cleanly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import zarr
from typer.testing import CliRunner

from commands.cli import app
from physics.calibration import CalibrationError, check_fit
from physics.pseudo_labels import Block, solve_block
from physics.socp import MAX_WRENCH, SocpInputs, SocpSolver, grasp_matrix
from physics.socp_problem import SocpConfig
from schemas.real import STATUS_NAMES
from tests.physics.test_socp import hand_pose, table_frame
from tests.reliability.recording import make_recording, write_recording

runner = CliRunner()


# ---------------------------------------------------------------------------------------- SOCP
def test_an_overflowing_wrench_is_never_optimal() -> None:
    pts, normals, c, _ = table_frame()
    for w in (np.full(6, 1e200), np.array([1e300, 0, 0, 0, 0, 0]), np.full(6, 5e153)):
        # |w|^2 overflows to inf here: the old `inf <= inf` shortcut called this "optimal" with zero force
        sol = SocpSolver(SocpConfig()).solve_frame(SocpInputs(pts, normals, c, hand_pose(), w))
        assert not sol.valid and sol.status in {"invalid_input", "implausible_wrench"}, sol
        assert np.all(sol.forces == 0)


def test_a_wrench_beyond_any_grasp_is_refused_per_frame() -> None:
    pts, normals, c, _ = table_frame()
    sol = SocpSolver(SocpConfig()).solve_frame(
        SocpInputs(pts, normals, c, hand_pose(), np.array([0, 0, -2 * MAX_WRENCH, 0, 0, 0]))
    )
    assert not sol.valid and sol.status == "implausible_wrench" and "exceeds" in sol.reason
    ok = SocpSolver(SocpConfig()).solve_frame(
        SocpInputs(pts, normals, c, hand_pose(), grasp_matrix(pts, hand_pose()) @ table_frame()[3].ravel())
    )
    assert ok.valid and ok.status == "optimal"


def test_an_unexplainable_wrench_is_flagged_invalid_per_frame() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    # two frames: the wrench of forces the table can give, and its opposite: a pull no cone allows
    push = grasp_matrix(pts, pose) @ f_true.ravel()
    pull = -push
    block = Block(
        points=np.stack([pts, pts]),
        normals=np.stack([normals, normals]),
        prob=np.stack([c, c]),
        hand_pose=np.stack([pose, pose]),
        wrench=np.stack([push, pull]),
        solve=np.array([True, True]),
    )
    _, status, residual, reasons = solve_block(block, SocpConfig())
    assert STATUS_NAMES[status[0]] == "optimal" and residual[0] < 0.01 * np.linalg.norm(push)
    assert STATUS_NAMES[status[1]] == "invalid" and "implausible wrench residual" in reasons[1]


# ---------------------------------------------------------------------------------------- calibration
@pytest.mark.parametrize(
    ("scale", "r2", "expected"),
    [
        (-1.0, 0.99999, "expected a positive scale"),
        (0.0, 0.9, "expected a positive scale"),
        (float("nan"), 0.9, "expected a positive scale"),
        (50.0, 0.99, "expected 0.1 ≤ scale ≤ 10.0"),
        (0.01, 0.99, "expected 0.1 ≤ scale ≤ 10.0"),
        (1.0, 0.1, "fit.r2: expected ≥ 0.5"),
    ],
)
def test_implausible_calibrations_are_refused(scale: float, r2: float, expected: str) -> None:
    with pytest.raises(CalibrationError, match=expected):
        check_fit(scale, r2)
    check_fit(0.9, 0.9997)  # the default world's


def _root(tmp_path: Path, episode_frames: tuple[int, ...] = (20, 20)) -> Path:
    (tmp_path / "rec").mkdir()
    rec = write_recording(make_recording(episode_frames), tmp_path / "rec")
    (tmp_path / "params.yaml").write_text(json.dumps({"measure": {"source": "import", "path": str(rec)}}))
    return tmp_path


def _run(*stages: str) -> list:
    return [runner.invoke(app, ["run", "stage", s]) for s in stages]


def test_a_flipped_calibration_sign_stops_before_any_label(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = _root(tmp_path)
    monkeypatch.chdir(root)
    assert _run("measure")[0].exit_code == 0
    # a recording past import's checks with its tactile side flipped (the applied wrench is right):
    # the fit would give scale -1 with r² 1 and label-real would write flipped forces
    cal = zarr.open_group(str(root / "artifacts/real/calibration.zarr"), mode="a")
    cal["markers"][...] = -cal["markers"][...]
    res = _run("calibrate")[0]
    assert res.exit_code == 2 and "expected a positive scale" in res.output and "Traceback" not in res.output
    assert not (root / "artifacts/real/calibration.json").exists()
    # and a calibration.json edited by hand is checked again where it is used
    (root / "artifacts/real/calibration.json").write_text(json.dumps({"scale": -1.0}))
    res = _run("label-real")[0]
    assert res.exit_code == 2 and "scale: expected 0.1 ≤ scale ≤ 10.0, found -1.0" in res.output
    assert not (root / "artifacts/real/labels.zarr").exists()


def test_an_absurd_sensor_stiffness_is_refused_at_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rec = make_recording()
    rec.measured_attrs["sensor_model"]["k_t"] = rec.calibration_attrs["sensor_model"]["k_t"] = 1e300
    (tmp_path / "rec").mkdir()
    write_recording(rec, tmp_path / "rec")
    (tmp_path / "params.yaml").write_text(json.dumps({"measure": {"source": "import", "path": str(tmp_path / "rec")}}))
    monkeypatch.chdir(tmp_path)
    res = _run("measure")[0]
    assert res.exit_code == 2 and "measured.attrs.sensor_model.k_t: expected 0.001 ≤ value ≤ 100000" in res.output


# ---------------------------------------------------------------------------------------- legal edge cases
@pytest.mark.parametrize("episodes", [(20, 0, 20), (0, 20, 0), (1, 1, 20), (1,), (2, 3)])
def test_empty_and_one_frame_episodes_label_and_replay(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, episodes: tuple[int, ...]
) -> None:
    root = _root(tmp_path, episodes)
    monkeypatch.chdir(root)
    results = _run("measure", "calibrate", "label-real", "replay")
    for r in results:
        assert r.exit_code == 0, r.output
    n, kept = sum(episodes), [e for e, k in enumerate(episodes) if k]
    empty = [e for e, k in enumerate(episodes) if k == 0]
    measured = zarr.open_group(str(root / "artifacts/real/measured.zarr"), mode="r")
    labels = zarr.open_group(str(root / "artifacts/real/labels.zarr"), mode="r")
    replay = zarr.open_group(str(root / "artifacts/real/replay.zarr"), mode="r")
    # measure skips the empty ones once, with a warning and a note; every later stage sees none
    assert measured.attrs["scf"].get("notes", {}).get("empty_episodes", []) == empty
    assert ("skipping" in results[0].output and "empty episode" in results[0].output) is bool(empty)
    np.testing.assert_array_equal(np.diff(measured["frame_offsets"][...]), [episodes[e] for e in kept])
    np.testing.assert_array_equal(
        measured["episode"][...], np.repeat(np.arange(len(kept)), [episodes[e] for e in kept])
    )
    assert labels["prob"].shape[0] == n and replay["markers"].shape[0] == n
    assert len(replay.attrs["pads"]) == len(kept)


def test_label_real_and_replay_skip_empty_episodes_themselves(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Defence in depth: an empty episode that reaches them (a measured.zarr from elsewhere) is skipped too."""
    root = _root(tmp_path, (20, 20))
    monkeypatch.chdir(root)
    assert _run("measure", "calibrate")[1].exit_code == 0
    m = zarr.open_group(str(root / "artifacts/real/measured.zarr"), mode="a")
    for name, values in (
        ("frame_offsets", np.array([0, 20, 20, 40])),
        ("episode_tool", np.array([0, 1, 1], np.int32)),
        ("grasp_half_gap", np.full(3, 0.005)),
    ):
        dims, dtype = m[name].metadata.dimension_names, m[name].dtype
        del m[name]
        m.create_array(name, shape=values.shape, dtype=dtype, dimension_names=dims)[...] = values
    m["episode"][...] = np.repeat(np.array([0, 2], np.int32), 20)
    for r in _run("label-real", "replay"):
        assert r.exit_code == 0 and "skipped 1 empty episode(s) of the recording: [1]" in r.output, r.output
    for name in ("labels", "replay"):
        notes = zarr.open_group(str(root / f"artifacts/real/{name}.zarr"), mode="r").attrs["scf"]["notes"]
        assert notes == {"empty_episodes": [1]}
