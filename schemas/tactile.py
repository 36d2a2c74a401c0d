"""Schema of artifacts/sim/tactile.zarr: the sensor's marker field and the wrench a rig computes from it."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

CHANNELS = ("u_x", "u_y", "e")

TACTILE = ArtifactSpec(
    name="tactile",
    version=1,
    description="Marker field (u_x, u_y, e) per pad and marker, aligned with dynamics frames",
    sizes={"sensor": 2, "marker": 63, "channel": 3, "dof": 6},
    arrays={
        "markers": ArraySpec(
            dims=("frame", "sensor", "marker", "channel"),
            dtype="float32",
            units="m",
            description="shear displacement u_x, u_y and indentation depth e",
        ),
        "wrench_tac": ArraySpec(
            dims=("frame", "dof"),
            dtype="float64",
            units="N | N m",
            description="grasp wrench from the markers by the inverse linear model, in G",
        ),
    },
    attrs=("channels", "effects"),
)
