"""Schema of artifacts/semantic/parts.zarr: the semantic field, per-point part probabilities of every tool."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

PARTS = ArtifactSpec(
    name="parts",
    version=1,
    description="Part probabilities of every sim tool point and every measured tool point (stage semantic)",
    arrays={
        "sim_prob": ArraySpec(
            dims=("tool", "point", "part"),
            dtype="float32",
            units="1",
            bounds=(0.0, 1.0),
            finite=True,
            description="over attrs part_names; 0 on parts the tool's category lacks",
        ),
        "measured_prob": ArraySpec(
            dims=("measured_tool", "point", "part"),
            dtype="float32",
            units="1",
            bounds=(0.0, 1.0),
            finite=True,
            description="the measured tools' observed points",
        ),
        "held_out": ArraySpec(
            dims=("tool",),
            dtype="bool",
            units="1",
            description="sim tool held out of training (its mIoU is the sim score)",
        ),
    },
    attrs=("part_names", "category_names", "features"),
)
