"""Schema of what `scf predict` writes (FILE.zarr): a model's field on frames of a recording, and its provenance.

Not a pipeline artifact (no stage writes it; docs/predict.md): the same store layout and validation, so
`xr.open_zarr(FILE, consolidated=False)` and `pipeline.store.open_artifact(FILE, PREDICTIONS)` both read it.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from schemas.artifacts import ArraySpec, ArtifactSpec
from schemas.base import StrictModel

PREDICTIONS = ArtifactSpec(
    name="predictions",
    version=1,
    description="A trained model's contact probability, decisions and force on every tool point of chosen frames",
    sizes={"xyz": 3},
    arrays={
        "frame": ArraySpec(dims=("frame",), dtype="int64", units="index", description="frame of the recording"),
        "episode": ArraySpec(
            dims=("frame",),
            dtype="int32",
            units="index",
            description="episode of the recording (empty ones dropped, as measure does)",
        ),
        "tool": ArraySpec(dims=("frame",), dtype="int32", units="index"),
        "t": ArraySpec(dims=("frame",), dtype="float64", units="s"),
        "points": ArraySpec(
            dims=("frame", "point", "xyz"),
            dtype="float32",
            units="m",
            description="tool points in the world frame (the model's input)",
        ),
        "prob": ArraySpec(dims=("frame", "point"), dtype="float32", units="1", bounds=(0.0, 1.0), finite=True),
        "decision": ArraySpec(
            dims=("frame", "point"),
            dtype="bool",
            units="1",
            description="prob >= attrs threshold (the model's calibrated decision)",
        ),
        "decision_05": ArraySpec(
            dims=("frame", "point"), dtype="bool", units="1", description="prob >= 0.5 (the paper's decision)"
        ),
        "force": ArraySpec(
            dims=("frame", "point", "xyz"), dtype="float32", units="N", finite=True, description="world frame"
        ),
    },
    attrs=("variant", "threshold", "calibrated", "use_prob"),
)


class ModelSource(StrictModel):
    path: str
    hash: str = Field(description="pipeline.store.content_hash of the model directory")
    config: dict[str, Any] = Field(description="its config.json")


class RecordingSource(StrictModel):
    path: str
    manifest_sha256: str | None = Field(
        description="sha256 of its manifest.json (which lists every file's); None without one"
    )
    hash: str | None = Field(description="content hash of the directory, only when it has no manifest")
    dropped_empty_episodes: list[int]


class CalibrationSource(StrictModel):
    path: str
    hash: str
    scale: float = Field(
        description="calibration.json `scale`: the markers are multiplied by it unless tactile_calibration is matrix"
    )
    tactile_calibration: Literal["scalar", "matrix"] = Field(
        "scalar",
        description="how the markers reached the model: times `scale`, or through each pad's calibration matrix "
        "(the model's config.json `cloud.tactile_calibration`, which the calibration must be able to give)",
    )


class PredictProvenance(StrictModel):
    """The `scf` attribute of FILE.zarr: everything its bytes depend on."""

    command: str = "scf predict"
    package_version: str
    model: ModelSource
    recording: RecordingSource
    calibration: CalibrationSource
    seed: int = Field(description="the environment points' generator is item_rng(seed, 'evaluate', 7), evaluate's")
    env_points: int
    env_radius: float
    batch: int
    device: str
    frames: str = Field(description="the --frames selection as given ('all' when none)")
