"""Schema of artifacts/eval/frames.zarr: per-frame scores, for drilling down from the tables."""

from __future__ import annotations

from schemas.artifacts import ArraySpec, ArtifactSpec

SPLITS = ("sim", "real_scraper", "real_crayon", "real_peeler")

EVAL_FRAMES = ArtifactSpec(
    name="eval_frames",
    # 2: counts_cal, force_gt_sq and points, so a run's FrameScores (and its orderings) rebuild from its rows;
    # 3: near_surface, so the near-surface contrasts rebuild from them too
    version=3,
    description="One row per (split, variant, frame): contact counts and squared force errors",
    arrays={
        "split": ArraySpec(dims=("row",), dtype="int8", units="index", description="index into attrs split_names"),
        "variant": ArraySpec(dims=("row",), dtype="int8", units="index", description="index into attrs variant_names"),
        "frame": ArraySpec(dims=("row",), dtype="int64", units="index", description="frame of the split's source"),
        "episode": ArraySpec(dims=("row",), dtype="int32", units="index"),
        "f1": ArraySpec(
            dims=("row",),
            dtype="float64",
            units="1",
            description="per-frame F1 at c >= 0.5 against the pseudo-GT (NaN: no valid pseudo-label, no contact "
            "either side, or no probability head)",
        ),
        "force_sq_err": ArraySpec(
            dims=("row",), dtype="float64", units="N^2", description="sum over points (NaN: no valid pseudo-label)"
        ),
        "f1_oracle": ArraySpec(
            dims=("row",),
            dtype="float64",
            units="1",
            description="against the oracle (NaN: no oracle, no contact either side, or no probability head)",
        ),
        "force_sq_err_oracle": ArraySpec(dims=("row",), dtype="float64", units="N^2"),
        "counts": ArraySpec(
            dims=("row", "count"),
            dtype="float64",
            units="1",
            description="true positives, false positives, false negatives at c >= 0.5 against the "
            "truth the tables use (the oracle on a real split when it exists): the pooled "
            "F1 of any set of rows, for paired comparisons across runs (`scf loop`); NaN where the truth "
            "is the pseudo-GT and the frame has no valid pseudo-label",
        ),
        "counts_cal": ArraySpec(
            dims=("row", "count"),
            dtype="float64",
            units="1",
            description="as counts, the prediction at the model's calibrated decision threshold (f1_cal)",
        ),
        "force_gt_sq": ArraySpec(
            dims=("row",),
            dtype="float64",
            units="N^2",
            description="sum over points of the squared force of the truth the tables use (the oracle where "
            "force_sq_err_oracle is finite, else the pseudo-GT of force_sq_err); NaN where the frame has none",
        ),
        "points": ArraySpec(
            dims=("row",),
            dtype="float64",
            units="1",
            description="tool points scored in the frame (NaN where the truth the tables use has none)",
        ),
        "near_surface": ArraySpec(
            dims=("row",),
            dtype="int8",
            units="1",
            description="1 where the frame's clearance as the side's own geometry gives it lies within "
            "evaluate.near_surface_band of the surface (learning/near_surface.py), 0 beyond it, -1 where the split "
            "is not cut (the peelers)",
        ),
    },
    sizes={"count": 3},
    attrs=("split_names", "variant_names"),
)
