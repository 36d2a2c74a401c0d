"""Where the residual lives (RMSE by covariate bins) and whether it holds structure no library effect explains.

The flexible model is a varying-coefficient regression: within each bin of one covariate, the residual
(3 channels) is regressed on the model's own field, its rate and its spatial Laplacian (plus an offset):

    r ≈ B_bin · [1, M, dM/dt, ∇²M]

so "the gain, the lag or the spatial spread of the response changes with this covariate" is one model,
fitted on training episodes and scored on held-out ones. A covariate carries structure when its binned
model predicts held-out residual better than the same regression without bins (the global one).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import laplace

from physics.diagnose.evidence import paired_p, relative_gain
from physics.pads import COLS, ROWS
from physics.stats import holm

#: covariates with few discrete values: one bin per value
DISCRETE = ("marker_row", "marker_col", "episode")
#: weight (in values) of the pull of each bin's coefficients towards the pooled regression
PRIOR_VALUES = 200.0


def finite(x: np.ndarray) -> np.ndarray:
    """Covariate values with +-inf (e.g. shear ratio with no normal load) pinned to the finite extremes."""
    fin = x[np.isfinite(x)]
    hi, lo = (float(fin.max()), float(fin.min())) if fin.size else (0.0, 0.0)
    return np.nan_to_num(x, nan=0.0, posinf=hi, neginf=lo)


def bin_index(x: np.ndarray, name: str, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """(bin of every value, bin edges (n_bins + 1,)): quantile bins, or one bin per value for discrete ones."""
    if name in DISCRETE:
        values = np.unique(x)
        return np.searchsorted(values, x), np.append(values - 0.5, values[-1] + 0.5)
    edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, bins + 1)))
    if len(edges) < 2:
        edges = np.array([edges[0], edges[0]])
    return np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2), edges


def where(sq: np.ndarray, covs: dict[str, np.ndarray], bins: int) -> dict[str, list[list[float]]]:
    """RMSE of the residual per covariate bin: {name: [[lo, hi, rmse], ...]}; sq is the per-value squared error."""
    out = {}
    for name, x in covs.items():
        idx, edges = bin_index(x, name, bins)
        n = len(edges) - 1
        count = np.bincount(idx, minlength=n)
        total = np.bincount(idx, weights=sq, minlength=n)
        out[name] = [
            [float(edges[i]), float(edges[i + 1]), float(np.sqrt(total[i] / count[i]))] for i in range(n) if count[i]
        ]
    return out


def regressors(model: np.ndarray, t: np.ndarray) -> np.ndarray:
    """[1, M, dM/dt, ∇²M] per value: (T, 2, 63, 10) from a model field (T, 2, 63, 3), each block scaled to ~1."""
    rate = np.gradient(model, t, axis=0) if len(t) > 1 else np.zeros_like(model)
    grid = model.reshape(model.shape[0], 2, ROWS, COLS, 3)
    lap = np.stack([laplace(grid[..., c], mode="nearest") for c in range(3)], axis=-1).reshape(model.shape)
    ones = np.ones((*model.shape[:-1], 1))
    return np.concatenate([ones, model, rate, lap], axis=-1)


def _normal_equations(x: np.ndarray, y: np.ndarray, idx: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin X'X (B, F, F) and X'Y (B, F, 3) of one episode's values."""
    f = x.shape[1]
    xtx, xty = np.zeros((n_bins, f, f)), np.zeros((n_bins, f, y.shape[1]))
    for b in np.unique(idx):  # a handful of bins, not points
        m = idx == b
        xtx[b], xty[b] = x[m].T @ x[m], x[m].T @ y[m]
    return xtx, xty


def _heldout_mse(
    xs: Sequence[np.ndarray], ys: Sequence[np.ndarray], idxs: Sequence[np.ndarray], n_bins: int, folds: np.ndarray
) -> np.ndarray:
    """Held-out MSE per episode of the binned regression fitted on the other folds."""
    eqs = [_normal_equations(x, y, i, n_bins) for x, y, i in zip(xs, ys, idxs, strict=True)]
    xtx_all = np.stack([e[0] for e in eqs])
    xty_all = np.stack([e[1] for e in eqs])
    counts = np.array([np.bincount(i, minlength=n_bins) for i in idxs])  # (E, B) values per bin
    eye = np.eye(xs[0].shape[1])
    out = np.empty(len(xs))
    for k in np.unique(folds):
        train = folds != k
        xtx, xty = xtx_all[train].sum(axis=0), xty_all[train].sum(axis=0)
        # each bin shrinks towards the pooled fit with the weight of PRIOR_VALUES values: a bin that holds
        # few training values (or none: a held-out episode alone in it) predicts like the pooled model
        per_value = np.trace(xtx.sum(axis=0)) / max(counts[train].sum(), 1) / len(eye)
        lam = PRIOR_VALUES * per_value * eye
        pooled = np.linalg.solve(xtx.sum(axis=0) + 1e-12 * per_value * eye, xty.sum(axis=0))
        beta = np.linalg.solve(xtx + lam, xty + lam @ pooled)  # (B, F, 3)
        for e in np.flatnonzero(~train):
            pred = np.einsum("nf,nfc->nc", xs[e], beta[idxs[e]])
            out[e] = float(np.mean((ys[e] - pred) ** 2))
    return out


def _design(models: Sequence[np.ndarray], times: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The flexible model's regressors per episode, (N, 10), each column scaled to unit RMS over all episodes."""
    xs = [regressors(m, t).reshape(-1, 10) for m, t in zip(models, times, strict=True)]
    scale = np.sqrt(np.mean(np.concatenate(xs) ** 2, axis=0))
    return [x / np.where(scale > 0, scale, 1.0) for x in xs]


def binned_heldout(
    residuals: Sequence[np.ndarray],
    models: Sequence[np.ndarray],
    times: Sequence[np.ndarray],
    covs: Sequence[dict[str, np.ndarray]],
    folds: np.ndarray,
    bins: int,
    name: str,
) -> tuple[np.ndarray, np.ndarray]:
    """(per-episode MSE of the residual, its held-out MSE after the binned model of covariate `name`)."""
    xs = _design(models, times)
    ys = [r.reshape(-1, 3) for r in residuals]
    idx, edges = bin_index(finite(np.concatenate([c[name].ravel() for c in covs])), name, bins)
    split = np.split(idx, np.cumsum([len(x) for x in xs])[:-1])
    return np.array([float(np.mean(y**2)) for y in ys]), _heldout_mse(xs, ys, split, len(edges) - 1, folds)


def unexplained(
    residuals: Sequence[np.ndarray],
    models: Sequence[np.ndarray],
    times: Sequence[np.ndarray],
    covs: Sequence[dict[str, np.ndarray]],
    folds: np.ndarray,
    bins: int,
    alpha: float,
    min_gain: float,
) -> dict:
    """{"flag", "covariates" (best first), "tests": per covariate gain and p}: structure left in the residual.

    flag: some covariate's binned model removes a significant (Holm over covariates, paired over episodes)
    share >= min_gain of the held-out residual. covariates: those whose binned model also beats the global
    (unbinned) regression by a significant share >= min_gain, by that share.
    """
    xs = _design(models, times)
    ys = [r.reshape(-1, 3) for r in residuals]
    zero = np.array([float(np.mean(y**2)) for y in ys])
    one = [np.zeros(len(x), dtype=int) for x in xs]
    glob = _heldout_mse(xs, ys, one, 1, folds)
    names = [n for n in covs[0] if n != "episode"]
    pooled = {n: finite(np.concatenate([c[n].ravel() for c in covs])) for n in names}
    tests = {}
    for n in names:
        idx, edges = bin_index(pooled[n], n, bins)
        split = np.split(idx, np.cumsum([len(x) for x in xs])[:-1])
        mse = _heldout_mse(xs, ys, split, len(edges) - 1, folds)
        tests[n] = {
            "gain": relative_gain(zero, mse),
            "p": paired_p(zero, mse),
            "gain_vs_global": relative_gain(glob, mse),
            "p_vs_global": paired_p(glob, mse),
        }
    passed = holm({n: v["p"] for n, v in tests.items()}, alpha)
    flag = any(passed[n] and tests[n]["gain"] >= min_gain for n in names)
    beats = holm({n: v["p_vs_global"] for n, v in tests.items()}, alpha)
    carriers = sorted(
        (n for n in names if flag and beats[n] and tests[n]["gain_vs_global"] >= min_gain),
        key=lambda n: (-tests[n]["gain_vs_global"], n),
    )
    return {
        "flag": bool(flag),
        "covariates": carriers,
        "global": {"gain": relative_gain(zero, glob), "p": paired_p(zero, glob)},
        "tests": tests,
    }
