"""Params section `diagnose`: how residuals are binned, candidates fitted and effects accepted (docs/design.md 8)."""

from __future__ import annotations

from pydantic import Field

from schemas.base import StrictModel


class DiagnoseParams(StrictModel):
    folds: int = Field(5, ge=2, le=50, description="grouped cross-validation folds over episodes")
    alpha: float = Field(0.05, gt=0.0, le=0.5, description="family-wise level of the paired tests (Holm)")
    min_gain: float = Field(0.02, ge=0.0, le=1.0, description="smallest share of held-out MSE an effect must remove")
    collinear: float = Field(
        0.9, ge=0.0, le=1.0, description="|cos| of two fitted residual shapes above which candidates are confusable"
    )
    close: float = Field(
        0.9,
        ge=0.0,
        le=1.0,
        description="a collinear candidate reaching this share of the best's held-out gain is confusable",
    )
    max_steps: int = Field(4, ge=0, le=20, description="effects added at most by greedy forward selection")
    bins: int = Field(8, ge=2, le=64, description="quantile bins per covariate")
    max_evals: int = Field(40, ge=0, le=10_000, description="local optimizer evaluations per fit (after the grid)")
    bootstrap: int = Field(1000, ge=10, le=100_000, description="episode resamples for intervals and stability")
    mu: float = Field(1.0, gt=0.0, le=5.0, description="friction coefficient of the shear-ratio covariate F_t/(mu F_n)")
    worst: int = Field(3, ge=1, le=20, description="worst episodes drawn as quiver plots")
