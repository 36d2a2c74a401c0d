"""Contact-field losses (paper appendix "Contact Field Loss Functions").

    L_total = lambda_prob L_prob + lambda_force (lambda_mag L_mag + lambda_dir L_dir)

L_prob: focal loss in the soft-label form, alpha on the *positive* class (0.9; torchvision's default
puts 0.25 on positives, the opposite), gamma 0.75; or plain BCE for the `bce` ablation.
L_mag: MSE on force norms weighted by w = clip(log(1 + |f_gt|), 1, 3) (forces in N; log(1+x) < 1
below e - 1 = 1.72 N, so every small force gets the floor weight 1).
L_dir: 1 - cos(f_pred, f_gt) over the points with |f_gt| > 5 mN, averaged over those points of the
whole batch; 0 when there are none.
All terms average over every point given (the caller passes the tool points only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

#: floor of probabilities / (1 - p) before logs and fractional powers (their gradients blow up at 0)
PROB_EPS = 1e-7


@dataclass(frozen=True)
class LossConfig:
    lambda_prob: float = 1.0
    lambda_force: float = 2.0
    lambda_mag: float = 1.5
    lambda_dir: float = 1.0
    gamma: float = 0.75
    alpha: float = 0.9  # weight of the positive class
    prob_loss: str = "focal"  # "focal" | "bce" (ablation)
    use_prob: bool = True  # False: the `no-prob` variant drops the probability term
    dir_threshold: float = 0.005  # N
    weight_min: float = 1.0
    weight_max: float = 3.0
    cos_eps: float = 1e-8
    force_unit: float = 1.0  # N: the magnitude loss compares |f| / force_unit (the paper's: 1 N)

    def __post_init__(self) -> None:
        if self.prob_loss not in ("focal", "bce"):
            raise ValueError(f"prob_loss must be 'focal' or 'bce', not {self.prob_loss!r}")


def _log_probs(pred: torch.Tensor, from_logits: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(p, 1 - p, log p, log(1 - p)), exact through logsigmoid when given logits."""
    if from_logits:
        p, q = torch.sigmoid(pred), torch.sigmoid(-pred)
        return p, q, F.logsigmoid(pred), F.logsigmoid(-pred)
    p = pred.clamp(PROB_EPS, 1.0 - PROB_EPS)
    return p, 1.0 - p, p.log(), (1.0 - p).log()


def focal_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    gamma: float = 0.75,
    alpha: float = 0.9,
    from_logits: bool = False,
) -> torch.Tensor:
    """Soft-label focal loss, mean over points.

    L = -[alpha y (1 - p)^gamma log p + (1 - alpha)(1 - y) p^gamma log(1 - p)] for y in [0, 1]; with
    hard labels this is the usual -alpha_t (1 - p_t)^gamma log p_t.
    """
    p, q, logp, logq = _log_probs(pred, from_logits)
    y = target.to(pred.dtype)
    pos = alpha * y * q.clamp_min(PROB_EPS).pow(gamma) * logp
    neg = (1.0 - alpha) * (1.0 - y) * p.clamp_min(PROB_EPS).pow(gamma) * logq
    return -(pos + neg).mean()


def bce_loss(pred: torch.Tensor, target: torch.Tensor, from_logits: bool = False) -> torch.Tensor:
    """Binary cross-entropy with soft targets, mean over points (the `bce` ablation)."""
    _, _, logp, logq = _log_probs(pred, from_logits)
    y = target.to(pred.dtype)
    return -(y * logp + (1.0 - y) * logq).mean()


def magnitude_weights(f_gt: torch.Tensor, lo: float = 1.0, hi: float = 3.0) -> torch.Tensor:
    """Adaptive weights clip(log(1 + |f_gt|), lo, hi), shape f_gt.shape[:-1]."""
    return torch.log1p(torch.linalg.vector_norm(f_gt, dim=-1)).clamp(lo, hi)


def magnitude_loss(
    f_pred: torch.Tensor, f_gt: torch.Tensor, lo: float = 1.0, hi: float = 3.0, unit: float = 1.0
) -> torch.Tensor:
    """Adaptive-weighted MSE on force norms: mean of w (|f_pred| - |f_gt|)^2 / unit^2 (weights from N)."""
    err = (torch.linalg.vector_norm(f_pred, dim=-1) - torch.linalg.vector_norm(f_gt, dim=-1)) / unit
    return (magnitude_weights(f_gt, lo, hi) * err.square()).mean()


def direction_loss(
    f_pred: torch.Tensor, f_gt: torch.Tensor, threshold: float = 0.005, eps: float = 1e-8
) -> torch.Tensor:
    """Mean of 1 - f_pred.f_gt / max(|f_pred||f_gt|, eps) over points with |f_gt| > threshold, else 0."""
    ng = torch.linalg.vector_norm(f_gt, dim=-1)
    mask = ng > threshold
    if not bool(mask.any()):
        return (f_pred * 0.0).sum()  # zero that keeps the graph (backward stays valid)
    np_ = torch.linalg.vector_norm(f_pred, dim=-1)
    cos = (f_pred * f_gt).sum(-1) / (np_ * ng).clamp_min(eps)
    return (1.0 - cos[mask]).mean()


def total_loss(
    prob_pred: torch.Tensor,
    f_pred: torch.Tensor,
    prob_gt: torch.Tensor,
    f_gt: torch.Tensor,
    cfg: LossConfig | None = None,
    from_logits: bool = True,
) -> dict[str, torch.Tensor]:
    """All terms and their weighted total: keys prob, mag, dir, force, total.

    prob_pred (B, T) logits (from_logits=True, what `ContactFieldNet.forward_raw` gives) or
    probabilities; f_pred / f_gt (B, T, 3) in N; prob_gt (B, T) soft labels in [0, 1].
    """
    cfg = cfg or LossConfig()
    if cfg.prob_loss == "focal":
        lp = focal_loss(prob_pred, prob_gt, cfg.gamma, cfg.alpha, from_logits)
    else:
        lp = bce_loss(prob_pred, prob_gt, from_logits)
    lm = magnitude_loss(f_pred, f_gt, cfg.weight_min, cfg.weight_max, cfg.force_unit)
    ld = direction_loss(f_pred, f_gt, cfg.dir_threshold, cfg.cos_eps)
    lf = cfg.lambda_mag * lm + cfg.lambda_dir * ld
    total = cfg.lambda_force * lf + (cfg.lambda_prob * lp if cfg.use_prob else 0.0)
    return {"prob": lp, "mag": lm, "dir": ld, "force": lf, "total": total}


def optimal_constant(target: torch.Tensor | np.ndarray, cfg: LossConfig | None = None) -> float:
    """The probability p that minimises the probability loss when predicted for every point: the
    trivial model's answer, where a prior-initialised head should start.

    With focal alpha 0.9 on positives it lies far above the base rate (0.31 at a 3 % contact rate: the
    positive weight outbids the rare positives), and a head started at RetinaNet's 0.01-0.02 spends a
    short run climbing towards it, ending below 0.5 on the contacts of one run and above on the next.
    For BCE it is the mean soft label. target: soft labels in [0, 1], any shape.
    """
    from scipy.optimize import minimize_scalar  # imported here: only the train stage needs it

    cfg = cfg or LossConfig()
    y = torch.as_tensor(target, dtype=torch.float64).ravel()
    if y.numel() == 0:
        raise ValueError("optimal_constant needs at least one label")
    lo = 1e-4
    if cfg.prob_loss == "bce":
        return float(y.mean().clamp(lo, 1.0 - lo))

    def loss(p: float) -> float:
        return float(focal_loss(torch.full_like(y, p), y, cfg.gamma, cfg.alpha))

    return float(minimize_scalar(loss, bounds=(lo, 1.0 - lo), method="bounded", options={"xatol": 1e-6}).x)
