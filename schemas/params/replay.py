"""Params section `replay`: how measured episodes drive the model's sensor."""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class ReplayParams(StrictModel):
    rest_frames: int = Field(
        5, ge=1, le=1000, description="pre-contact frames that define the tool's rest pose in the hand"
    )
    noise_frames: int = Field(10, ge=2, le=1000, description="pre-contact frames of the contact gate")
    noise_k: float = Field(3.0, ge=0.5, le=20.0, description="gate = mean + k std of the pre-contact signal")
    filters: bool = Field(
        False,
        description="apply the paper's post-processing filters to the replay (and, in diagnose, "
        "to the measured field); off compares raw markers like for like",
    )
    in_hand_drift: bool = Field(
        False,
        description="fit, per episode, a drift of the recorded tool pose in the hand "
        "(a rate since rest, 6 dof) to the measured markers and replay without it "
        "(docs/closing-the-gap.md): a rig whose tool slips slowly in the hand",
    )
