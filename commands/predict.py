"""`scf predict`: a trained model run on an imported recording, written to FILE.zarr (docs/predict.md).

A command, not a stage: its inputs are the user's (any model directory, any recording), not the DAG's. Every
input is checked before the first frame is computed, and the output is built beside --out and renamed into
place, so a bad input or a crash leaves nothing (or the previous file, under --force) at --out.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer

from pipeline.cli import out as console
from pipeline.cli import user_errors
from pipeline.errors import UserError

if TYPE_CHECKING:
    from learning.predict import Model
    from physics.calibration import MarkerCalibration
    from physics.world import Recording
    from schemas.params import Params

#: frames per chunk of the stream (rounded up to a multiple of the batch, so batches are evaluate's)
CHUNK_FRAMES = 256


def cloud_rng(seed: int) -> np.random.Generator:
    """The generator evaluate draws every split's environment points from (its `clouds` stream)."""
    from learning.predict import EVALUATE_STREAMS
    from pipeline.runtime import item_rng

    return item_rng(seed, "evaluate", EVALUATE_STREAMS["clouds"])


def parse_frames(spec: str | None, n: int) -> np.ndarray:
    """--frames: comma-separated indices and half-open ranges `a:b` (`a:` to the end), sorted and unique."""
    if spec is None or spec.strip() in ("", "all"):
        return np.arange(n, dtype=np.int64)
    picked: list[np.ndarray] = []
    for part in spec.split(","):
        lo, sep, hi = part.strip().partition(":")
        try:
            a = int(lo) if lo else 0
            b = (int(hi) if hi else n) if sep else a + 1
        except ValueError:
            raise UserError(f"--frames: expected indices and ranges like 0:32,40, found {part.strip()!r}") from None
        if not (0 <= a < b <= n):
            raise UserError(
                f"--frames: expected frames within [0, {n - 1}] (the recording has {n}), found {part.strip()!r}"
            )
        picked.append(np.arange(a, b, dtype=np.int64))
    return np.unique(np.concatenate(picked))


def _calibration_json(path: Path) -> dict[str, Any]:
    """calibration.json (the calibrate stage's), its `scale` within the range that stage accepts."""
    from physics.calibration import SCALE_RANGE

    if not path.is_file():
        raise UserError(
            f"--calibration: expected a calibration.json file (scf run stage calibrate), found {path} (missing)"
        )
    try:
        doc = json.loads(path.read_text())
        scale = doc.get("scale")
    except (ValueError, AttributeError, UnicodeDecodeError):
        raise UserError(
            f"--calibration: {path}: expected a JSON object with a number 'scale', found invalid JSON"
        ) from None
    lo, hi = SCALE_RANGE
    if (
        isinstance(scale, bool)
        or not isinstance(scale, (int, float))
        or not (math.isfinite(scale) and lo <= scale <= hi)
    ):
        raise UserError(f"--calibration: {path}: scale: expected a number in [{lo}, {hi}], found {scale!r}")
    return doc


def _calibration(path: Path | None, rec: Recording, recording: Path, p: Params) -> tuple[dict[str, Any], Path]:
    """(calibration.json's content, its source): the file's, or fitted from the recording's own loading protocol
    with the calibrate stage's code and params, so a recording and a model are all a user needs."""
    if path is not None:
        return _calibration_json(path), path
    from physics.calibration import CalibrationError, fit_calibration

    try:
        fit = fit_calibration(
            rec.calibration,
            rec.calibration_attrs,
            p.calibrate.settle_fraction,
            p.calibrate.force_only,
            where=f"--recording {recording}: calibration.zarr",
        )
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    return fit, recording / "calibration.zarr"


def _markers(calibration: dict[str, Any], model: Model, source: Path) -> MarkerCalibration:
    """The markers as the model saw them in training (its config's `cloud.tactile_calibration`)."""
    from physics.calibration import CalibrationError, MarkerCalibration

    try:
        out = MarkerCalibration.of(calibration, model.config.tactile_calibration)
    except CalibrationError as exc:
        raise UserError(f"--calibration {source}: {exc}") from None
    if out.how != model.config.tactile_calibration:
        raise UserError(
            f"--calibration {source}: model: expected a calibration with per-pad matrices (the model's "
            "cloud.tactile_calibration is 'matrix'), found a scalar one (a one-axis session)"
        )
    return out


def _recording(path: Path) -> tuple[Recording, list[int]]:
    """The recording validated as `measure` validates an import, its empty episodes dropped as measure drops them."""
    from stages.recording import check_recording, drop_empty_episodes, read_recording

    if not path.is_dir():
        raise UserError(
            f"--recording: expected a recording directory (docs/measurement-format.md), found {path} (missing)"
        )
    try:
        rec = read_recording(path)
        check_recording(rec)
    except UserError as exc:  # the import's messages name measure.path, the option of the stage
        raise UserError(str(exc).replace("measure.path", "--recording")) from None
    empty = np.flatnonzero(np.diff(rec.measured["frame_offsets"]) == 0).tolist()
    return (drop_empty_episodes(rec) if empty else rec), empty


def _model(path: Path) -> Model:
    from learning.predict import PredictError, load_model

    try:
        return load_model(path)
    except PredictError as exc:
        raise UserError(f"--model {path}: {exc}") from None


def _write(
    tmp: Path,
    model: Model,
    measured: dict[str, np.ndarray],
    frames: np.ndarray,
    markers: MarkerCalibration,
    settings: dict[str, Any],
    provenance: dict[str, Any],
) -> None:
    """FILE.zarr at tmp: per-frame arrays first, the field appended chunk by chunk as it is computed."""
    from learning.predict import predict, recording_inputs
    from pipeline.runtime import progress_bar
    from pipeline.store import ArtifactWriter
    from schemas.predictions import PREDICTIONS

    w = ArtifactWriter(tmp, PREDICTIONS)
    w.write("frame", frames)
    for name in ("episode", "tool", "t"):
        w.write(name, measured[name][frames])
    rows = {k: w.appender(k, len(frames)) for k in ("points", "prob", "decision", "decision_05", "force")}
    rng, batch = cloud_rng(settings["seed"]), settings["batch"]
    step = math.ceil(CHUNK_FRAMES / batch) * batch
    with progress_bar() as progress:
        task = progress.add_task(f"predict {model.variant.name}", total=len(frames))
        for lo in range(0, len(frames), step):
            inputs = list(recording_inputs(measured, markers, frames[lo : lo + step]))
            pred = predict(
                model,
                inputs,
                rng,
                env_points=settings["env_points"],
                env_radius=settings["env_radius"],
                batch=batch,
                device=settings["device"],
            )
            rows["points"].append(np.stack([f.tool_points for f in inputs]).astype(np.float32))
            for k in ("prob", "decision", "decision_05", "force"):
                rows[k].append(getattr(pred, k))
            progress.advance(task, len(inputs))
    w.set_attrs(
        variant=model.variant.name,
        threshold=model.threshold,
        calibrated=model.calibrated,
        use_prob=model.variant.use_prob,
    )
    w.finalize(provenance)


def _commit(tmp: Path, out: Path) -> None:
    """Move the finished group into place; an existing --out (under --force) is replaced only now."""
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.replace(out, old / out.name)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


@user_errors
def predict_cmd(
    model_dir: Annotated[Path, typer.Option("--model", help="a trained model directory (artifacts/models/<variant>)")],
    recording: Annotated[Path, typer.Option("--recording", help="a recording directory in the import format")],
    out: Annotated[Path, typer.Option("--out", help="the zarr group to write (FILE.zarr)")],
    calibration: Annotated[
        Path | None,
        typer.Option(
            "--calibration",
            help="calibration.json of this recording's rig (the calibrate stage's: artifacts/real/calibration.json); "
            "default: fitted from the recording's own calibration.zarr as the calibrate stage fits it",
        ),
    ] = None,
    device: Annotated[str, typer.Option("--device", help="cpu or cuda")] = "cpu",
    frames: Annotated[str | None, typer.Option("--frames", help="frames to run, e.g. 0:64,100 (default: all)")] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="seed of the environment points (default: the params' seed)")
    ] = None,
    params: Annotated[
        Path,
        typer.Option(
            "--params",
            "-p",
            help="params file: seed, evaluate.batch, calibrate (and train.env_points/env_radius for a model whose "
            "config.json has no `cloud`)",
        ),
    ] = Path("params.yaml"),
    force: Annotated[
        bool, typer.Option("--force", help="replace an existing --out (only once the new one is complete)")
    ] = False,
) -> None:
    """Run a trained model on a recording: contact probability, decisions and 3-D force per frame and tool point."""
    from learning.predict import PredictError, check_recording_shapes
    from pipeline.params import load_params
    from pipeline.store import content_hash
    from schemas.params import Params
    from schemas.predictions import CalibrationSource, ModelSource, PredictProvenance, RecordingSource

    if out.exists() and not force:
        raise UserError(f"--out: expected a new path, found {out} (it exists; pass --force to replace it)")
    if device not in ("cpu", "cuda"):
        raise UserError(f"--device: expected cpu or cuda, found {device!r}")
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UserError("--device: expected cuda to be available, found no CUDA device (torch sees none)")
    p = load_params(params) if params.is_file() else Params()
    loaded = _model(model_dir)
    cloud = loaded.config.cloud or p.train  # a model written before `cloud`: the params' clouds
    settings = {
        "seed": p.seed if seed is None else seed,
        "env_points": int(cloud.env_points),
        "env_radius": float(cloud.env_radius),
        "batch": p.evaluate.batch,
        "device": device,
    }
    rec, empty = _recording(recording)
    cal, calibration_source = _calibration(calibration, rec, recording, p)
    markers = _markers(cal, loaded, calibration_source)
    try:
        check_recording_shapes(loaded, rec.measured)
    except PredictError as exc:
        raise UserError(f"--recording {recording}: {exc}") from None
    chosen = parse_frames(frames, len(rec.measured["t"]))
    manifest = recording / "manifest.json"
    import pipeline

    provenance = PredictProvenance(
        package_version=pipeline.__version__,
        model=ModelSource(path=str(model_dir), hash=content_hash(model_dir), config=loaded.config.document()),
        recording=RecordingSource(
            path=str(recording),
            manifest_sha256=content_hash(manifest) if manifest.is_file() else None,
            hash=None if manifest.is_file() else content_hash(recording),
            dropped_empty_episodes=empty,
        ),
        calibration=CalibrationSource(
            path=str(calibration_source),
            hash=content_hash(calibration_source),
            scale=markers.scale,
            tactile_calibration=markers.how,
        ),
        frames=frames or "all",
        **settings,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        _write(tmp_dir / out.name, loaded, rec.measured, chosen, markers, settings, provenance.model_dump(mode="json"))
        _commit(tmp_dir / out.name, out)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    console.print(f"[green]wrote[/] {out} ({len(chosen)} frames, {loaded.variant.name})")
