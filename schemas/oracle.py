"""Schema of artifacts/real/oracle.zarr: a world's truth, read only by evaluation and benchmarks."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

ORACLE = ArtifactSpec(
    name="oracle",
    version=2,
    description=(
        "True contact probability, forces and grasp wrench of a world's frames, parts of its tools (empty for imports)"
    ),
    sizes={"xyz": 3, "dof": 6},
    arrays={
        "prob": ArraySpec(dims=("frame", "point"), dtype="float32", units="1", bounds=(0.0, 1.0)),
        "force": ArraySpec(dims=("frame", "point", "xyz"), dtype="float32", units="N", description="world frame"),
        "wrench": ArraySpec(
            dims=("frame", "dof"), dtype="float64", units="N | N m", description="true grasp wrench, in G"
        ),
        "tool_part": ArraySpec(
            dims=("tool", "point"),
            dtype="int8",
            units="index",
            description=(
                "true part of every measured tool point, index into the tools' part_names (physics.tools.PART_NAMES)"
            ),
        ),
    },
    attrs=("available", "source"),
)
