"""`scf predict` and learning.predict: evaluate's predictions bit for bit, the documented API, bad inputs exit 2."""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
import zarr
from typer.testing import CliRunner, Result

from commands.cli import app
from physics.world import Recording
from pipeline.context import StageContext, run_stage
from pipeline.params import load_params
from pipeline.registry import get_stage

REPO = Path(__file__).resolve().parents[2]
runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tiny_pipeline: Path) -> Path:
    """The tiny pipeline with `aligned` trained (on top of sim-only, which it fine-tunes)."""
    for variant in ("sim-only", "aligned"):
        if not (tiny_pipeline / f"artifacts/models/{variant}/weights.pt").is_file():
            run_stage(f"train@{variant}", "params.yaml", root=tiny_pipeline)
    return tiny_pipeline


@pytest.fixture(scope="module")
def recording(trained: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny world exported as a recording: the same world the pipeline's measure stage ran."""
    out = tmp_path_factory.mktemp("rec") / "recording"
    res = runner.invoke(
        app,
        [
            "world",
            "export",
            "--config",
            str(REPO / "worlds/tiny.yaml"),
            "--params",
            str(trained / "params.yaml"),
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    return out


def _predict(
    root: Path, rec: Path, out: Path, *extra: str, model: Path | None = None, calibration: Path | None = None
) -> Result:
    return runner.invoke(
        app,
        [
            "predict",
            "--model",
            str(model or root / "artifacts/models/aligned"),
            "--recording",
            str(rec),
            "--out",
            str(out),
            "--params",
            str(root / "params.yaml"),
            "--calibration",
            str(calibration or root / "artifacts/real/calibration.json"),
            *extra,
        ],
    )


def _evaluate_predictions(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(frames, prob, force) of `aligned` on each real split, through the evaluate stage's own functions."""
    from learning.model_dir import ModelConfig
    from stages.datasets import SIM_INPUTS, marker_calibration, real_source, sim_source
    from stages.evaluate import _predict as evaluate_predict
    from stages.evaluate import _split_frames

    stage = get_stage("evaluate")
    ctx = StageContext(
        stage=stage,
        params=load_params(root / "params.yaml"),
        params_path=Path("params.yaml"),
        root=root,
        staging=None,
        streams=stage.rng_streams(),
    )
    try:
        markers = marker_calibration(ctx.read_json("calibration"), ctx.params.train)
        real = real_source(ctx.read("measured"), ctx.read("real_labels"), markers)
        splits = _split_frames(
            sim_source(*map(ctx.read, SIM_INPUTS)), real, ctx.params, lambda i: ctx.rng("split-frames", i)
        )
        model = ctx.read_variant_dir("model", "aligned")
        out = {}
        for name in ("real_scraper", "real_crayon"):
            src, frames = splits[name]
            prob, force = evaluate_predict(
                model,
                ModelConfig.read(model),
                src.inputs(frames),
                {},
                ctx.rng("clouds"),
                ctx.params.train,
                ctx.params.evaluate.batch,
            )
            out[name] = (frames, prob, force)
        return out
    finally:
        ctx.unpin()


def test_predict_reproduces_evaluate_bit_for_bit(trained: Path, recording: Path, tmp_path: Path) -> None:
    want = _evaluate_predictions(trained)
    threshold = json.loads((trained / "artifacts/models/aligned/config.json").read_text())["threshold"]
    for split, (frames, prob, force) in want.items():
        assert len(frames), split
        out = tmp_path / f"{split}.zarr"
        res = _predict(trained, recording, out, "--frames", ",".join(map(str, frames)))
        assert res.exit_code == 0, res.output
        g = zarr.open_group(str(out), mode="r")
        assert np.array_equal(g["frame"][:], frames)
        assert np.array_equal(g["prob"][:], prob), split
        assert np.array_equal(g["force"][:], force), split
        assert np.array_equal(g["decision"][:], prob >= threshold)
        assert np.array_equal(g["decision_05"][:], prob >= 0.5)
        scf = g.attrs["scf"]
        assert scf["model"]["config"]["variant"]["name"] == "aligned" and scf["seed"] == 7
        assert scf["recording"]["manifest_sha256"].startswith("sha256:") and scf["calibration"]["scale"] > 0
        assert g.attrs["threshold"] == threshold and g.attrs["calibrated"] is True


def test_without_calibration_json_the_recordings_own_protocol_gives_the_same_scale(
    trained: Path, recording: Path, tmp_path: Path
) -> None:
    """No --calibration: the scale is fitted from the recording's calibration.zarr by the calibrate stage's code,
    which on an exported world is the calibrate stage's own result, so the predictions are the same bytes."""
    frames = "0:8"
    with_json = _predict(trained, recording, tmp_path / "a.zarr", "--frames", frames)
    args = [
        "predict",
        "--model",
        str(trained / "artifacts/models/aligned"),
        "--recording",
        str(recording),
        "--out",
        str(tmp_path / "b.zarr"),
        "--params",
        str(trained / "params.yaml"),
        "--frames",
        frames,
    ]
    fitted = runner.invoke(app, args)
    assert with_json.exit_code == 0 and fitted.exit_code == 0, fitted.output
    a, b = zarr.open_group(str(tmp_path / "a.zarr"), mode="r"), zarr.open_group(str(tmp_path / "b.zarr"), mode="r")
    want = json.loads((trained / "artifacts/real/calibration.json").read_text())["scale"]
    assert b.attrs["scf"]["calibration"]["scale"] == want
    assert b.attrs["scf"]["calibration"]["path"].endswith("calibration.zarr")
    for k in ("prob", "force"):
        assert np.array_equal(a[k][:], b[k][:]), k


def test_the_documented_example_runs(
    trained: Path, recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    block = re.findall(r"```python\n(.*?)```", (REPO / "docs/predict.md").read_text(), flags=re.S)[-1]
    (tmp_path / "artifacts").symlink_to(trained / "artifacts")
    shutil.copytree(recording, tmp_path / "recording")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "docs/predict.md", "exec"), scope)  # the doc's own example, run as written
    assert scope["result"].prob.shape == (len(scope["frames"]), 256)
    assert scope["result"].force.shape == (len(scope["frames"]), 256, 3)


# ------------------------------------------------------------------------------------------ bad inputs
def _model_copy(root: Path, tmp: Path, edit: Callable[[Path], None]) -> Path:
    model = tmp / "model"
    shutil.copytree(root / "artifacts/models/aligned", model)
    edit(model)
    return model


def _edit_config(fn: Callable[[dict], object]) -> Callable[[Path], None]:
    def edit(model: Path) -> None:
        config = json.loads((model / "config.json").read_text())
        fn(config)
        (model / "config.json").write_text(json.dumps(config))

    return edit


def _wrong_weights(model: Path) -> None:
    state = torch.load(model / "weights.pt", weights_only=True)
    state.pop(next(iter(state)))
    torch.save(state, model / "weights.pt")


MODEL_CASES = {
    "no config": (lambda m: (m / "config.json").unlink(), "config.json: expected a file"),
    "missing key": (_edit_config(lambda c: c.pop("net")), "config.json: net: expected the keys"),
    "old net": (_edit_config(lambda c: c["net"].pop("normalize_xyz")), "config.json: net: expected the fields"),
    "other variant layout": (
        _edit_config(lambda c: c["variant"].update(tactile="grid")),
        "config.json: variant.tactile: expected 'cloud'",
    ),
    "unknown variant": (_edit_config(lambda c: c["variant"].update(name="semantic")), "config.json: variant.name"),
    "bad threshold": (_edit_config(lambda c: c.update(threshold=1.5)), "threshold must be a number in (0, 1)"),
    "wrong weights": (_wrong_weights, "weights.pt: expected the parameters"),
}


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_a_bad_model_directory_exits_2(case: str, trained: Path, recording: Path, tmp_path: Path) -> None:
    edit, message = MODEL_CASES[case]
    out = tmp_path / "p.zarr"
    res = _predict(trained, recording, out, model=_model_copy(trained, tmp_path, edit))
    assert res.exit_code == 2 and message in res.output, res.output
    assert not out.exists() and not list(tmp_path.glob(".p.zarr*"))


def _rewritten(recording: Path, tmp: Path, fn: Callable[[Recording], None]) -> Path:
    """The recording read, changed by fn, exported again (with a valid manifest)."""
    from stages.recording import export_recording, read_recording

    rec = read_recording(recording)
    fn(rec)
    out = tmp / "changed"
    export_recording(rec, out)
    return out


def _flip_a_chunk(recording: Path, tmp: Path) -> Path:
    out = tmp / "flipped"
    shutil.copytree(recording, out)
    chunk = next(p for p in sorted((out / "measured.zarr/markers").rglob("*")) if p.is_file() and p.name != "zarr.json")
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    return out


def _fewer_points(rec: Recording) -> None:
    rec.measured["tool_points"] = rec.measured["tool_points"][:, :128]
    rec.measured["tool_normals"] = rec.measured["tool_normals"][:, :128]


def _other_format(recording: Path, tmp: Path) -> Path:
    """format_version 2 in measured.zarr's attributes, the manifest rewritten to match (a valid manifest)."""
    from stages.recording import write_manifest

    out = tmp / "v2"
    shutil.copytree(recording, out)
    meta = out / "measured.zarr/zarr.json"
    doc = json.loads(meta.read_text())
    doc["attributes"]["format_version"] = 2
    meta.write_text(json.dumps(doc))
    write_manifest(out)
    return out


RECORDING_CASES = {
    "missing": (lambda r, t: t / "nowhere", "--recording: expected a recording directory"),
    "corrupt chunk": (_flip_a_chunk, "manifest.json"),
    "fails validation": (_other_format, "format_version"),
    "points of another model": (
        lambda r, t: _rewritten(r, t, _fewer_points),
        "measured.tool_points: expected 256 points per tool (the model's n_tool), found 128",
    ),
}


@pytest.mark.parametrize("case", sorted(RECORDING_CASES))
def test_a_bad_recording_exits_2(case: str, trained: Path, recording: Path, tmp_path: Path) -> None:
    make, message = RECORDING_CASES[case]
    out = tmp_path / "p.zarr"
    res = _predict(trained, make(recording, tmp_path), out)
    assert res.exit_code == 2 and message in res.output, res.output
    assert not out.exists() and not list(tmp_path.glob(".p.zarr*"))


def test_bad_arguments_exit_2(trained: Path, recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.zarr"
    n = zarr.open_group(str(recording / "measured.zarr"), mode="r")["t"].shape[0]
    for args, message in (
        (("--frames", f"0:{n + 1}"), f"--frames: expected frames within [0, {n - 1}]"),
        (("--frames", "3:x"), "--frames: expected indices and ranges"),
        (("--device", "tpu"), "--device: expected cpu or cuda"),
    ):
        res = _predict(trained, recording, out, *args)
        assert res.exit_code == 2 and message in res.output, res.output
        assert not out.exists()
    bad = tmp_path / "calibration.json"
    bad.write_text(json.dumps({"gain": 1.0}))
    res = _predict(trained, recording, out, calibration=bad)
    assert res.exit_code == 2 and "--calibration" in res.output and "scale: expected a number" in res.output
    assert not out.exists()


def test_an_existing_out_needs_force_and_a_failure_leaves_nothing(
    trained: Path, recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "p.zarr"
    assert _predict(trained, recording, out, "--frames", "0:2").exit_code == 0
    before = sorted(p.name for p in out.rglob("*"))
    res = _predict(trained, recording, out, "--frames", "0:3")
    assert res.exit_code == 2 and "--out: expected a new path" in res.output and "--force" in res.output
    assert zarr.open_group(str(out), mode="r")["frame"].shape == (2,)

    import learning.predict

    def fail(*args: object, **kwargs: object) -> None:
        raise RuntimeError("interrupted")

    monkeypatch.setattr(learning.predict, "predict", fail)
    res = _predict(trained, recording, out, "--frames", "0:3", "--force")
    assert res.exit_code != 0 and isinstance(res.exception, RuntimeError)
    assert sorted(p.name for p in out.rglob("*")) == before  # the previous file, untouched
    assert [p.name for p in tmp_path.iterdir()] == ["p.zarr"]  # no temporary left beside it
    monkeypatch.undo()
    assert _predict(trained, recording, out, "--frames", "0:3", "--force").exit_code == 0
    assert zarr.open_group(str(out), mode="r")["frame"].shape == (3,)
