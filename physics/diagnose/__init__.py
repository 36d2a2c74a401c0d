"""Diagnose (docs/design.md 8): where the model's sensor fails on measured episodes, and which effect is missing.

    result = diagnose(episodes, current=resolve(specs, registry), registry=registry)

`episodes` pair each measured trial with the model's sensor state for it (the replay stage's output);
`current` is the model's effect chain. The result is the `diagnose.json` contract (docs/diagnose.md):
held-out RMSE of the model and the noise floor, ranked candidates with fitted params, held-out gain,
interval, p-value and verdict, the accepted list (greedy forward selection), ambiguous pairs, the
unexplained-structure flag with the covariates that carry it, and RMSE by covariate bins.

Evidence is per episode throughout (grouped cross-validation, paired tests on per-episode held-out
errors, Holm's correction, bootstrap over episodes): marker residuals are spatially correlated, so
per-marker likelihoods would accept spurious effects.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from physics.diagnose.episodes import Episode, episode_sigmas, floor_mse, noise_floor, noise_sigma, observed
from physics.diagnose.evidence import bootstrap_gain, paired_p, relative_gain, selection_stability
from physics.diagnose.fit import (
    CandidateFit,
    EffectList,
    Evaluator,
    Stats,
    backfit,
    baseline,
    fit_candidate,
    fit_with_pads,
    group_folds,
)
from physics.diagnose.lookalikes import lookalike
from physics.diagnose.pads import PadSpread, at_pads, pad_dependent, pads_of
from physics.diagnose.residual import floor_interval, near_misses, step_tests, verdict
from physics.diagnose.space import ParamSpace, name_seed
from physics.diagnose.structure import binned_heldout, finite, unexplained, where
from physics.effects.base import Applied, Effect
from physics.pads import COLS, PADS, ROWS
from physics.sensor import FilterConfig
from physics.sensor_state import covariates
from physics.stats import holm
from schemas.params.diagnose import DiagnoseParams

_PARAMS = DiagnoseParams()

__all__ = ["DiagnoseConfig", "Diagnosis", "Episode", "PadSpread", "diagnose", "run"]

Mapper = Callable[..., list]


@dataclass(frozen=True)
class DiagnoseConfig:
    """folds: grouped CV folds over episodes; alpha: family-wise level (Holm); min_gain: smallest held-out
    MSE share worth an effect; collinear: |cos| of two candidates' fitted residual shapes above which they
    are confusable when the data cannot tell them apart (the best not significantly better, or the other
    reaching `close` of its held-out gain); max_steps: greedy additions; bins: quantile bins per covariate;
    max_evals: local optimizer evaluations per fit; bootstrap: episode resamples; mu: friction for the shear-ratio
    covariate; seed: folds, bootstrap and the noise-floor draw."""

    folds: int = _PARAMS.folds  # the defaults are the diagnose section's (schemas/params/diagnose.py)
    alpha: float = _PARAMS.alpha
    min_gain: float = _PARAMS.min_gain
    collinear: float = _PARAMS.collinear
    close: float = _PARAMS.close
    max_steps: int = _PARAMS.max_steps
    bins: int = _PARAMS.bins
    max_evals: int = _PARAMS.max_evals
    bootstrap: int = _PARAMS.bootstrap
    mu: float = _PARAMS.mu
    seed: int = 0  # the global seed's (params.yaml `seed`)


@dataclass
class Diagnosis:
    """The contract (`summary`) and, per episode, the fields the plots show: measured and replayed
    (step-0 model, gain applied) relative to rest, and the final model's."""

    summary: dict[str, Any]
    measured: list[np.ndarray] = field(repr=False)
    replayed: list[np.ndarray] = field(repr=False)
    final: list[np.ndarray] = field(repr=False)


def _serial(fn: Callable, items: Sequence, label: str = "", **kwargs: Any) -> list:
    return [fn(item, **kwargs) for item in items]


def _fit(
    effect: type[Effect],
    evaluator: Evaluator,
    folds: np.ndarray,
    max_evals: int,
    base: Stats,
    screen: float,
    first: Evaluator | None = None,
    spread: PadSpread | None = None,
) -> CandidateFit:
    """A candidate's fit appended to the chain; a gel candidate also placed before the gel effects accepted
    in this run (`first`), the better held-out fit kept: gel effects do not commute, and an effect that acts
    before an accepted one (partial slip before coupling's spreading) cannot be fitted after it. With a pad
    `spread`, a candidate that reads the pads is fitted with each episode's pads profiled within it."""
    fitter = fit_candidate
    if spread is not None and pad_dependent(effect, evaluator.episodes, spread):
        fitter = partial(fit_with_pads, spread=spread)
    fit = fitter(evaluator, effect, folds, max_evals, base, screen)
    if first is None or effect.level != "gel":
        return fit
    other = fitter(first, effect, folds, max_evals, base, screen)
    return replace(other, placed_first=True) if other.heldout_mse.sum() < fit.heldout_mse.sum() else fit


def _record(fit: CandidateFit, base: np.ndarray, step: int, cfg: DiagnoseConfig) -> dict[str, Any]:
    rng = np.random.default_rng([cfg.seed, name_seed(fit.name), step])
    return {
        "name": fit.name,
        "params": fit.params.model_dump(mode="json"),
        "heldout_gain": relative_gain(base, fit.heldout_mse),
        "gain_ci": list(bootstrap_gain(base, fit.heldout_mse, cfg.bootstrap, rng)),
        "p_value": paired_p(base, fit.heldout_mse),
        "verdict": "rejected",
        "step": step,
        "heldout_rmse": float(np.sqrt(np.mean(fit.heldout_mse))),
        "base_gain": fit.gain,
        "insample_gain": fit.insample_gain,
        "refined": fit.refined,
        **({"pads_profiled": True} if fit.pads is not None else {}),
    }


def _cosine(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    dot = sum(float(np.vdot(x, y)) for x, y in zip(a, b, strict=True))
    na = np.sqrt(sum(float(np.vdot(x, x)) for x in a))
    nb = np.sqrt(sum(float(np.vdot(y, y)) for y in b))
    return dot / (na * nb) if na > 0 and nb > 0 else 0.0


def _shape(
    ev: Evaluator,
    registry: Mapping[str, type[Effect]],
    fit: CandidateFit,
    g0: float,
    base_fields: list[np.ndarray],
    first: Evaluator | None = None,
) -> list[np.ndarray]:
    """What a fitted candidate changes in the prediction, per episode (its residual shape), at its place
    (`first`: the model with candidates placed before the run's gel effects, for a fit placed there)."""
    ev = first if fit.placed_first and first is not None else ev
    ev = _at_pads(ev, fit)
    fields = ev.fields([Applied(registry[fit.name](), fit.params)])
    return [fit.gain * f - g0 * b for f, b in zip(fields, base_fields, strict=True)]


def _at_pads(ev: Evaluator, fit: CandidateFit) -> Evaluator:
    """The evaluator's model on the episodes at the pads fitted with `fit` (itself when there are none)."""
    if fit.pads is None:
        return ev
    return ev.with_episodes([at_pads(e, *v) for e, v in zip(ev.episodes, fit.pads, strict=True)])


def _confusable(
    ev: Evaluator,
    registry: Mapping[str, type[Effect]],
    fits: dict[str, CandidateFit],
    records: dict[str, dict[str, Any]],
    ranked: list[str],
    best: str,
    g0: float,
    base_fields: list[np.ndarray],
    cfg: DiagnoseConfig,
    first: Evaluator | None = None,
) -> list[dict[str, Any]]:
    """Candidates the data cannot tell apart from `best` (physics.diagnose.lookalikes), as `lookalikes` entries:

    - collinear: nearly collinear fitted residual shapes, and the best is not significantly better (paired)
      or barely better (the other reaches `close` of its gain);
    - rival: the other removes more held-out error than the best (which passed the test on consistency
      alone) and the best is not significantly better per episode;
    - inconsistent: the other removes more of the error in-sample (all episodes, one set of params) than the
      best does, though it does not hold out.
    """
    shape = _shape(ev, registry, fits[best], g0, base_fields, first)
    out = []
    for n in ranked:
        if n == best:
            continue
        close = records[n]["heldout_gain"] >= cfg.close * records[best]["heldout_gain"]
        p_best = paired_p(fits[n].heldout_mse, fits[best].heldout_mse)  # the best better than n, per episode
        if records[n]["heldout_gain"] > 0 and (close or p_best > cfg.alpha):
            cos = _cosine(shape, _shape(ev, registry, fits[n], g0, base_fields, first))
            records[n]["collinearity"] = cos
            rival = records[n]["heldout_gain"] > records[best]["heldout_gain"] and p_best > cfg.alpha
            if abs(cos) >= cfg.collinear or rival:
                why = "collinear" if abs(cos) >= cfg.collinear else "rival"
                out.append(lookalike(best, n, why, records, registry, cosine=cos, p_best_better=p_best))
                continue
        if fits[n].insample_gain > max(fits[best].insample_gain, cfg.min_gain):
            # inconsistent: n fits more of the error than the best when its params may serve all the episodes
            # at once, but not from some episodes to the others: the physics may be n's with params that
            # vary by episode (a friction by tool; the replay's pads against the rig's), and the best only the
            # share of it its shape carries everywhere (a gain beside partial slip, docs/diagnose.md)
            out.append(
                lookalike(
                    best,
                    n,
                    "inconsistent",
                    records,
                    registry,
                    insample_gain=fits[n].insample_gain,
                    best_insample_gain=fits[best].insample_gain,
                )
            )
    return out


def _misfit(
    s: _Search,
    ev: Evaluator,
    base: Stats,
    fit: CandidateFit,
    records: dict[str, dict[str, Any]],
    registry: Mapping[str, type[Effect]],
    cfg: DiagnoseConfig,
) -> list[dict[str, Any]]:
    """The best candidate as the misfit of an effect accepted before it in this run (docs/diagnose.md).

    One set of params per effect serves every episode; a real gel's need not (friction differs by tool, the
    model's pads by episode from the rig's), and what an accepted effect cannot fit in some episodes is
    structure a second effect takes, consistently enough to pass (partial slip accepted, then stiffening).
    Each accepted run effect is refitted per episode (its starting grid, the best point of each episode, the
    gain held): if that removes at least `close` of what the best removes in-sample, the best is not named:
    the step is ambiguous between it and the accepted effect with params that vary by episode (which stays
    accepted). Conservative by construction (an episode's own params fit its noise too): a second name
    survives only when it explains structure no per-episode variant of the first can.
    """
    every = np.ones(len(ev.episodes), dtype=bool)
    g0 = base.gain(every)
    base_sse = float(base.mse(g0).sum())
    own = base_sse * fit.insample_gain  # what the best removes in-sample
    if own <= 0:
        return []
    out = []
    for i in range(s.fixed, len(s.chain)):
        effect, params = s.chain[i]
        space = ParamSpace.of(type(effect))
        if space.dim == 0:
            continue
        best_e = base.mse(g0)  # the accepted params, every episode
        for u in space.grid():
            moved = [*s.chain[:i], Applied(effect, space.params(u)), *s.chain[i + 1 :]]
            best_e = np.minimum(best_e, Evaluator(ev.episodes, ev.observed, moved, ev.filters).stats().mse(g0))
        share = (base_sse - float(best_e.sum())) / own
        records[fit.name].setdefault("misfit_of", {})[effect.name] = share
        if share >= cfg.close:
            out.append(
                lookalike(fit.name, effect.name, "misfit", {**s.records, **records}, registry, per_episode_share=share)
            )
    return out


def _episode_covariates(ep: Episode, index: int, mu: float) -> dict[str, np.ndarray]:
    covs = covariates(ep.state, mu)
    covs["episode"] = np.full(next(iter(covs.values())).shape, float(index))
    return covs


def _where(
    eps: list[Episode], measured: list[np.ndarray], replayed: list[np.ndarray], bins: int, mu: float
) -> dict[str, Any]:
    """RMSE of measured − replayed by covariate bin, on the grid, per episode and category; worst episodes."""
    sq = [np.mean((m - r) ** 2, axis=-1) for m, r in zip(measured, replayed, strict=True)]  # (T, 2, 63)
    covs = [_episode_covariates(e, i, mu) for i, e in enumerate(eps)]
    pooled = {n: finite(np.concatenate([c[n].ravel() for c in covs])) for n in covs[0]}
    flat = np.concatenate([s.ravel() for s in sq])
    grid = np.sqrt(np.concatenate(sq).mean(axis=0)).reshape(PADS, ROWS, COLS)
    per_ep = np.sqrt([float(s.mean()) for s in sq])
    cats = sorted({e.category for e in eps})
    by_cat = {
        c: float(np.sqrt(np.mean([s.mean() for s, e in zip(sq, eps, strict=True) if e.category == c]))) for c in cats
    }
    worst = [int(i) for i in np.argsort(-per_ep, kind="stable")[:3]]
    return {
        "where": where(flat, pooled, bins),
        "grid": grid.round(12).tolist(),
        "episodes": [
            {"index": i, "name": e.name, "category": e.category, "rmse": float(per_ep[i])} for i, e in enumerate(eps)
        ],
        "categories": by_cat,
        "worst_episodes": worst,
    }


@dataclass
class _Search:
    """The forward selection's state: the model's chain, the effects not yet in it, and what each step found."""

    chain: list[Applied]
    pool: list[str]
    episodes: list[Episode]  # at the pads profiled with the accepted effects (the replay's until one reads them)
    spread: PadSpread | None = None  # where the rig's pads may lie per episode; None: the episodes' own are the rig's
    fixed: int = 0  # the model's own effects (chain[:fixed]): never refitted
    records: dict[str, dict[str, Any]] = field(default_factory=dict)
    accepted: list[str] = field(default_factory=list)
    ambiguous: list[list[str]] = field(default_factory=list)
    lookalikes: list[dict[str, Any]] = field(default_factory=list)  # why each ambiguous pair is, and the experiment
    steps: list[dict[str, Any]] = field(default_factory=list)
    first: tuple[float, list[np.ndarray]] | None = None  # the model's gain and fields before any step
    tests: dict[str, dict[str, Any]] = field(default_factory=dict)  # the last fitted step's, per candidate
    stopped: str = ""  # why the search ended (physics.diagnose.residual)

    def stop(self, why: str) -> bool:
        self.stopped = why
        return False


def run(
    episodes: Sequence[Episode],
    current: EffectList,
    registry: Mapping[str, type[Effect]],
    filters: FilterConfig | None = None,
    config: DiagnoseConfig = DiagnoseConfig(),
    mapper: Mapper = _serial,
    pads: PadSpread | None = None,
) -> Diagnosis:
    """Diagnose the model `current` on `episodes`; `mapper(fn, items, label=..., **kw)` runs the candidate fits.

    `pads`: the episodes' pads are the replay's nominal ones and the rig's lie per episode within this spread
    (physics.diagnose.pads); None when the episodes' pads are the sensor's own."""
    eps = list(episodes)
    if len(eps) < 3:
        raise ValueError(f"expected at least 3 measured episodes (grouped cross-validation), found {len(eps)}")
    filters = FilterConfig.off() if filters is None else filters
    cfg = config
    # the floor (noise) is a draw, not a response: the model's expectation leaves it out
    chain = [Applied(e, p) for e, p in current if e.covariates]
    on = {e.name for e, _ in current}
    pool = sorted(n for n, cls in registry.items() if n not in on and cls.covariates)
    meas = [observed(e, filters) for e in eps]
    folds = group_folds(len(eps), cfg.folds, cfg.seed)
    sigma = noise_sigma(eps)
    floor = noise_floor(eps, sigma, filters, cfg.seed)
    # each episode's floor with its own σ, a draw of its own: the floor's spread (physics.diagnose.residual)
    floors = floor_mse(eps, episode_sigmas(eps, sigma), filters, np.random.default_rng([cfg.seed, name_seed("floor")]))
    search = _Search(chain, pool, list(eps), pads, fixed=len(chain))
    for step in range(cfg.max_steps + 1):
        if not _step(search, step, meas, registry, filters, folds, cfg, mapper):
            break
    return _diagnosis(search, eps, meas, filters, folds, cfg, (floor, floors), sigma)


def _step(
    search: _Search,
    step: int,
    meas: list[np.ndarray],
    registry: Mapping[str, type[Effect]],
    filters: FilterConfig,
    folds: np.ndarray,
    cfg: DiagnoseConfig,
    mapper: Mapper,
) -> bool:
    """One step of the forward selection: score the model, fit every candidate, accept the best that passes
    (or mark the confusable ones ambiguous); False when the search ends here."""
    s = search
    eps = s.episodes
    ev = Evaluator(eps, meas, s.chain, filters)
    base_stats, base = baseline(ev, folds)
    g0 = base_stats.gain(np.ones(len(eps), dtype=bool))
    base_fields = ev.fields()
    if s.first is None:
        s.first = (g0, base_fields)
    s.steps.append(
        {
            "step": step,
            "effects": [e.name for e, _ in s.chain],
            "added": s.accepted[-1] if step else None,
            "heldout_rmse": float(np.sqrt(np.mean(base))),
            "base_gain": g0,
        }
    )
    if step == cfg.max_steps or not s.pool:
        return s.stop("max_steps" if s.pool else "no candidates")
    first = ev.placed_first(s.fixed)
    fits = {
        f.name: f
        for f in mapper(
            _fit,
            [registry[n] for n in s.pool],
            label=f"diagnose step {step}",
            evaluator=ev,
            folds=folds,
            max_evals=cfg.max_evals,
            base=base_stats,
            screen=cfg.min_gain,
            first=first,
            spread=s.spread,
        )
    }
    step_records = {n: _record(fits[n], base, step, cfg) for n in s.pool}
    s.records.update(step_records)
    passed = holm({n: r["p_value"] for n, r in step_records.items()}, cfg.alpha)
    s.tests = step_tests(step_records, passed, cfg.alpha, cfg.min_gain)
    ranked = sorted(s.pool, key=lambda n: (-step_records[n]["heldout_gain"], n))
    eligible = [n for n in ranked if passed[n] and step_records[n]["heldout_gain"] >= cfg.min_gain]
    if not eligible:
        return s.stop("nothing passed")
    best = eligible[0]
    partners = _confusable(ev, registry, fits, step_records, ranked, best, g0, base_fields, cfg, first)
    if not partners:
        partners = _misfit(s, ev, base_stats, fits[best], step_records, registry, cfg)
    if partners:
        for entry in partners:
            for n in entry["pair"]:
                if n not in s.accepted:  # an accepted effect whose misfit the best may be stays accepted
                    s.records[n]["verdict"] = "ambiguous"
            entry["step"] = step
        s.ambiguous += [entry["pair"] for entry in partners]
        s.lookalikes += partners
        return s.stop("ambiguous")
    rng = np.random.default_rng([cfg.seed, name_seed(best), 1000 + step])
    s.records[best]["stability"] = selection_stability(
        base, {n: fits[n].heldout_mse for n in eligible}, best, cfg.bootstrap, rng
    )
    s.records[best]["verdict"] = "accepted"
    s.accepted.append(best)
    s.chain.append(Applied(registry[best](), fits[best].params))
    s.pool.remove(best)
    if fits[best].pads is not None:  # the pads fitted with it are the rig's from now on
        s.episodes = [at_pads(e, *v) for e, v in zip(eps, fits[best].pads, strict=True)]
        ev = ev.with_episodes(s.episodes)
    if len(s.chain) > s.fixed:
        s.chain = backfit(ev, s.chain, s.fixed, cfg.max_evals)
        for effect, params in s.chain[s.fixed :]:
            s.records[effect.name]["params"] = params.model_dump(mode="json")
    return True


def _diagnosis(
    s: _Search,
    eps: list[Episode],
    meas: list[np.ndarray],
    filters: FilterConfig,
    folds: np.ndarray,
    cfg: DiagnoseConfig,
    floors: tuple[float, np.ndarray],
    sigma: float,
) -> Diagnosis:
    """The final model's fields, the structure they leave unexplained, what is left of the error (`floors`: the
    noise floor and each episode's floor MSE), and the summary diagnose.json holds."""
    floor = floors[0]
    final_ev = Evaluator(s.episodes, meas, s.chain, filters)
    g_final = final_ev.stats().gain(np.ones(len(eps), dtype=bool))
    final = [g_final * f for f in final_ev.fields()]
    assert s.first is not None
    g0, fields0 = s.first
    replayed = [g0 * f for f in fields0]
    covs = [_episode_covariates(e, i, cfg.mu) for i, e in enumerate(s.episodes)]
    structure = unexplained(
        [m - f for m, f in zip(meas, final, strict=True)],
        final,
        [e.state.t for e in eps],
        covs,
        folds,
        cfg.bins,
        cfg.alpha,
        cfg.min_gain,
    )
    absorbed = _absorbed(s, s.episodes, meas, filters, folds, cfg, structure, covs) if structure["flag"] else []
    order = {"accepted": 0, "ambiguous": 1, "rejected": 2}
    accepted = s.accepted
    candidates = sorted(
        s.records.values(),
        key=lambda r: (
            order[r["verdict"]],
            accepted.index(r["name"]) if r["name"] in accepted else 0,
            -r["heldout_gain"],
            r["name"],
        ),
    )
    located = _where(eps, meas, replayed, cfg.bins, cfg.mu)
    final_rmse = s.steps[-1]["heldout_rmse"]
    misses = near_misses(candidates, s.tests, s.lookalikes, final_rmse, s.steps[-1]["step"])
    rng = np.random.default_rng([cfg.seed, name_seed("floor"), 1])
    interval = floor_interval(floors[1], floor, cfg.bootstrap, rng)
    summary = {
        "heldout_rmse": {
            "model": s.steps[0]["heldout_rmse"],
            "noise_floor": floor,
            "final": final_rmse,
        },
        "residual": verdict(final_rmse, floor, interval, s.stopped, misses),
        "candidates": candidates,
        "accepted": accepted,
        "order": [e.name for e, _ in s.chain],
        "ambiguous": s.ambiguous,
        "lookalikes": s.lookalikes,
        "near_misses": misses,
        "unexplained": {
            "flag": structure["flag"],
            "covariates": structure["covariates"],
            "global": structure["global"],
            "tests": structure["tests"],
            "lookalikes": absorbed,
        },
        "where": located.pop("where"),
        "steps": s.steps,
        "pads": _pads_summary(s, eps),
        "noise_sigma": sigma,
        "folds": int(folds.max() + 1),
        "episodes_count": len(eps),
        **located,
    }
    return Diagnosis(summary, meas, replayed, final)


def _pads_summary(s: _Search, eps: list[Episode]) -> dict[str, Any]:
    """The pad nuisance: its spread, and each episode's (normal ratio, preload) where an accepted effect fitted them."""
    if s.spread is None:
        return {"spread": None, "fitted": False}
    values = np.array([pads_of(e) for e in s.episodes])
    fitted = any(not np.allclose(pads_of(a), pads_of(b)) for a, b in zip(eps, s.episodes, strict=True))
    return {
        "spread": {"normal_ratio": list(s.spread.normal_ratio), "preload": list(s.spread.preload)},
        "fitted": fitted,
        "replay": pads_of(eps[0]).tolist() if eps else [],
        "normal_ratio": values[:, 0].tolist(),
        "preload": values[:, 1].tolist(),
    }


#: an accepted effect is reported a look-alike of the unexplained structure when the flexible model of that
#: structure, fitted with the effect off, also removes at least this share of what the effect removes
ABSORBED = 0.5


def _absorbed(
    s: _Search,
    eps: list[Episode],
    meas: list[np.ndarray],
    filters: FilterConfig,
    folds: np.ndarray,
    cfg: DiagnoseConfig,
    structure: dict[str, Any],
    covs: list[dict[str, np.ndarray]],
) -> list[dict[str, Any]]:
    """Accepted effects that mostly absorb the structure the unexplained test flags (docs/diagnose.md).

    An effect fitted beside physics no library effect has takes the share of it that its shape can carry
    (a gain the mean of a load-dependent anisotropy). Per effect accepted in this run: with it off (the others
    kept, the gain refitted), the flexible model of the flagged covariate (the first, else the test's best)
    is fitted on the residual; the share of the effect's own reduction of the error that this model also
    removes (beyond what it removes with the effect on) says how much of the effect the flagged structure
    explains as well. From ABSORBED on, the effect is reported as a possible look-alike.
    """
    tests = structure["tests"]
    cov = (structure["covariates"] or sorted(tests, key=lambda n: (-tests[n]["gain"], n)))[0]
    times = [e.state.t for e in eps]

    def flexible(chain: list[Applied]) -> tuple[float, float]:
        ev = Evaluator(eps, meas, chain, filters)
        g = ev.stats().gain(np.ones(len(eps), dtype=bool))
        model = [g * f for f in ev.fields()]
        mse, held = binned_heldout(
            [m - f for m, f in zip(meas, model, strict=True)], model, times, covs, folds, cfg.bins, cov
        )
        return float(mse.sum()), float(np.maximum(mse - held, 0.0).sum())

    total, removed = flexible(s.chain)
    out = []
    for i in range(s.fixed, len(s.chain)):
        name = s.chain[i][0].name
        without, removed_without = flexible([*s.chain[:i], *s.chain[i + 1 :]])
        own = without - total  # what the effect removes in-sample
        if own <= 0:
            continue
        share = float(np.clip((removed_without - removed) / own, 0.0, 1.0))
        if share >= ABSORBED:
            out.append(
                {
                    "effect": name,
                    "covariate": cov,
                    "share": share,
                    "text": f"{name} is accepted, but the structure flagged along {cov} explains {share:.0%} of "
                    f"what {name} removes: {name} may stand in for physics no library effect models "
                    f"(a look-alike). Record episodes that vary {cov} at a fixed {name} to tell them "
                    f"apart, or write the effect the covariates point at (docs/diagnose.md).",
                }
            )
    return out


def diagnose(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """The `diagnose.json` contract: `run` with the same arguments, its summary only."""
    return run(*args, **kwargs).summary
