"""Schemas of the simulated labels: SDF contact probabilities and extrapolated contact forces."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

LABEL_PROB = ArtifactSpec(
    name="label_prob",
    version=1,
    description="Per-frame contact probability of every tool point from its signed distance to the environment",
    arrays={
        "prob": ArraySpec(dims=("frame", "point"), dtype="float32", units="1", bounds=(0.0, 1.0)),
        "sdf": ArraySpec(
            dims=("frame", "point"),
            dtype="float32",
            units="m",
            description="Open3D signed distance to the environment, negative inside",
        ),
    },
)

LABEL_FORCE = ArtifactSpec(
    name="label_force",
    version=1,
    description="Per-frame contact force on every tool point, extrapolated from the contact manifold and scaled "
    "so each frame's labels add up to the manifold's net normal force",
    sizes={"xyz": 3},
    arrays={
        "force": ArraySpec(
            dims=("frame", "point", "xyz"),
            dtype="float32",
            units="N",
            description="force on the tool at the point, world frame",
        ),
        "manifold_normal_total": ArraySpec(
            dims=("frame",),
            dtype="float64",
            units="N",
            description="norm of the vector sum of the manifold's normal forces F_j n_j",
        ),
        "label_normal_total": ArraySpec(
            dims=("frame",),
            dtype="float64",
            units="N",
            description="norm of the vector sum of the labels over points; equals "
            "manifold_normal_total wherever a point is within the gap",
        ),
    },
)
