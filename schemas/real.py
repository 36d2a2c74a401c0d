"""Schema of artifacts/real/labels.zarr: pseudo ground truth for the measured frames."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

STATUS_NAMES = ("no_contact", "optimal", "optimal_inaccurate", "no_candidates", "invalid")

REAL_LABELS = ArtifactSpec(
    name="real_labels",
    version=1,
    description="Heuristic contact probability and SOCP forces per measured frame",
    sizes={"xyz": 3},
    arrays={
        "prob": ArraySpec(dims=("frame", "point"), dtype="float32", units="1", bounds=(0.0, 1.0)),
        "force": ArraySpec(
            dims=("frame", "point", "xyz"),
            dtype="float32",
            units="N",
            description=(
                "force of the environment on the tool at the point, world frame: the solved forces' normal part "
                "where attrs normal_only is true (the sim labels' convention), friction included where false"
            ),
        ),
        "in_contact": ArraySpec(dims=("frame",), dtype="int8", units="1", bounds=(0, 1), description="contact gate"),
        "valid": ArraySpec(dims=("frame",), dtype="int8", units="1", bounds=(0, 1), description="labels usable"),
        "status": ArraySpec(dims=("frame",), dtype="int8", units="index", description="index into attrs status_names"),
        "wrench_residual": ArraySpec(
            dims=("frame",),
            dtype="float64",
            units="N | N m",
            description="|G f - W_tac| of the solution (0 out of contact, NaN when no solver solved it)",
        ),
        "wrench_tac": ArraySpec(
            dims=("frame", "dof"),
            dtype="float64",
            units="N | N m",
            description="calibrated tactile wrench change from the episode's first frame, in G",
        ),
    },
    attrs=("status_names", "reasons", "calibration_scale"),
)
