"""Params section `crayon_side`: the crayon-side test (stage `crayon-side`, docs/crayon-side.md).

Which end of a crayon lying on a holder to approach, decided from its scan by two policies trained alike, with
and without the semantic field. Sized so the default config runs in about 15 s on one core; params/paper.yaml
holds the paper's scale (30 trials per split, 60 epochs on 3 training crayons).
"""

from __future__ import annotations

from pydantic import Field

from schemas.base import Range, StrictModel


class UnseenTip(StrictModel):
    """Tip dimensions of an unseen-tip split's crayons, drawn uniformly; their bodies are drawn from
    tools.crayon. The stage refuses ranges that meet tools.crayon's in every tip dimension: the shape must be
    unseen. The defaults are the sharp split's."""

    tip_length: Range(0.003, 0.03, "m", (0.018, 0.028))
    tip_radius_ratio: Range(0.05, 0.9, "1", (0.05, 0.15), "flat tip radius / body radius")
    tip_offset_ratio: Range(0.0, 0.8, "1", (0.0, 0.1), "tip apex offset from the axis / body radius")


#: a worn crayon's tip: short, its flat end wide, centred
BLUNT = UnseenTip(tip_length=(0.003, 0.006), tip_radius_ratio=(0.6, 0.85), tip_offset_ratio=(0.0, 0.1))


class CrayonSideParams(StrictModel):
    train_crayons: int = Field(3, ge=1, le=1000, description="crayons the policies are trained on (the paper: 3)")
    train_poses: int = Field(24, ge=1, le=10_000, description="scans of every training crayon, each in its own pose")
    trials: int = Field(
        20,
        ge=1,
        le=10_000,
        description=(
            "trials per evaluated split (seen, sharp, blunt), each a new crayon in a new pose (the paper: 30)"
        ),
    )
    epochs: int = Field(60, ge=1, le=100_000, description="passes over the training scans (the paper: 60)")
    batch: int = Field(16, ge=1, le=4096, description="scans per policy step")
    lr: float = Field(3e-3, gt=0.0, le=1.0, description="Adam learning rate of both policies")
    hidden: int = Field(32, ge=4, le=4096, description="width of the policies' per-point and pooled layers")
    noise: float = Field(3e-4, ge=0.0, le=0.01, description="Gaussian noise on every scanned point (m)")
    view_tilt_deg: float = Field(
        30.0,
        ge=0.0,
        le=80.0,
        description=("the camera looks down at the holder from within this angle of the vertical, at a random azimuth"),
    )
    sharp: UnseenTip = Field(
        UnseenTip(), description=("the `sharp` split's tips: long, sharpened to near a point, centred (a pencil's)")
    )
    blunt: UnseenTip = Field(
        BLUNT, description="the `blunt` split's tips: short, flat and wide, centred (a worn crayon's)"
    )
    threads: int = Field(
        1, ge=0, le=256, description="torch CPU threads (0: torch's default); the bytes repeat at a given count"
    )
