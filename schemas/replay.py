"""Schema of artifacts/real/replay.zarr: the model's sensor response to each measured frame."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

REPLAY = ArtifactSpec(
    name="replay",
    version=1,
    description="Measured episodes replayed through the model's pads and sensor, aligned to measured frames",
    sizes={"sensor": 2, "marker": 63, "channel": 3, "shear": 2, "dof": 6},
    optional=("drift_rate",),
    arrays={
        "markers": ArraySpec(
            dims=("frame", "sensor", "marker", "channel"),
            dtype="float32",
            units="m",
            description="the model's marker field",
        ),
        "wrench_tac": ArraySpec(dims=("frame", "dof"), dtype="float64", units="N | N m"),
        "delta": ArraySpec(
            dims=("frame", "dof"),
            dtype="float64",
            units="m | rad",
            description="in-hand displacement from the measured hand and tool poses (less the "
            "fitted drift when replay.in_hand_drift is on)",
        ),
        "drift_rate": ArraySpec(
            dims=("replayed_episode", "dof"),
            dtype="float64",
            units="m/s | rad/s",
            description="replay.in_hand_drift: the recorded pose's fitted drift rate in the hand, "
            "per replayed (non-empty) episode",
        ),
        "pressure": ArraySpec(dims=("frame", "sensor", "marker"), dtype="float32", units="N"),
        "traction": ArraySpec(dims=("frame", "sensor", "marker", "shear"), dtype="float32", units="N"),
        "slip_velocity": ArraySpec(dims=("frame", "sensor", "marker", "shear"), dtype="float32", units="m/s"),
        "phase": ArraySpec(
            dims=("frame",), dtype="int8", units="index", bounds=(0, 2), description="from the measured contact gate"
        ),
    },
    attrs=("pad_fields", "pads", "effects"),
)
