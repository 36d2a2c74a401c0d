"""Fitting one candidate effect (with the base gain refitted jointly) under grouped cross-validation.

Per episode e and model response M_e (relative to its rest), with the measured field m_e, three
numbers are sufficient for any global gain g:

    MSE_e(g) = c_e - 2 g a_e + g^2 b_e,   a_e = <m_e, M_e>,  b_e = <M_e, M_e>,  c_e = <m_e, m_e>   (means)

and the best gain on a set of episodes S (each weighing equally) is g_S = sum_S a / sum_S b. So one
evaluation of the model on every episode serves every fold: a fold's fit reads its training
episodes' numbers only, and its held-out score the others' — no refit leaks across folds.

An effect with `channel_scales` (the camera gain: diag(s_x, s_y, s_z) after a rotation) is linear in
them when it acts last, so the same numbers per channel give its scales in closed form (`ChannelStats`):
only its other params (the rotation) are searched, a profile likelihood. A four-dimensional search of
the gain stalls short of the optimum, and at 10 x the noise the shortfall is taken for another effect.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from pydantic import BaseModel
from scipy.optimize import Bounds, minimize

from physics.diagnose.episodes import Episode, relative
from physics.diagnose.pads import PadSpread, at_pads, pads_of
from physics.diagnose.space import ParamSpace
from physics.effects.base import Applied, Effect, EffectChain, param_info
from physics.sensor import FilterConfig, apply_level, gel_response, observed_response

EffectList = EffectChain  # the model's chain, or a candidate's one link


@dataclass(frozen=True)
class Stats:
    """Per-episode sufficient statistics of one model response, (E,) each."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def gain(self, idx: np.ndarray) -> float:
        b = float(self.b[idx].sum())
        return float(self.a[idx].sum()) / b if b > 0 else 0.0

    def mse(self, g: float) -> np.ndarray:
        return np.maximum(self.c - 2.0 * g * self.a + g * g * self.b, 0.0)


@dataclass(frozen=True)
class ChannelStats:
    """Per-episode, per-channel statistics, (E, 3) each (`c` (E,)): one least-squares scale per channel.

    The per-channel numbers sum to the pooled ones (each is a mean over the whole field), so
    MSE_e(s) = c_e - 2 sum_k s_k a_ek + sum_k s_k^2 b_ek, and `gain`/`mse` mirror Stats's with s a vector.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def gain(self, idx: np.ndarray) -> np.ndarray:
        b = self.b[idx].sum(axis=0)
        return np.divide(self.a[idx].sum(axis=0), b, out=np.zeros(3), where=b > 0)

    def mse(self, g: np.ndarray) -> np.ndarray:
        return np.maximum(self.c - 2.0 * self.a @ g + self.b @ (g * g), 0.0)


class Evaluator:
    """The model's response on every episode for `current` + extra effects; the current gel part cached."""

    def __init__(
        self,
        episodes: Sequence[Episode],
        observed: Sequence[np.ndarray],
        current: EffectList,
        filters: FilterConfig,
        after: EffectList = (),
    ) -> None:
        self.episodes = list(episodes)
        self.observed = list(observed)
        self.current = list(current)
        self.after = list(after)  # gel effects that act after the extra ones (a candidate placed before them)
        self.filters = filters
        self._gel = [gel_response(e.state, self.current) for e in self.episodes]
        self._c = np.array([float(np.mean(m * m)) for m in self.observed])

    def fields(self, extra: EffectList = ()) -> list[np.ndarray]:
        """Model response relative to rest, per episode; `extra` effects act after the current ones of their
        level (and before `after`)."""
        chain = self.current + list(extra) + self.after
        out = []
        for ep, gel in zip(self.episodes, self._gel, strict=True):
            field = apply_level(gel, ep.state, extra, "gel") if extra else gel
            field = apply_level(field, ep.state, self.after, "gel") if self.after else field
            out.append(relative(observed_response(field, ep.state, chain, self.filters), ep.rest))
        return out

    def with_episodes(self, episodes: Sequence[Episode], observed: Sequence[np.ndarray] | None = None) -> Evaluator:
        """The same model on other episodes (the same ones at other pads, or a subset with its `observed`)."""
        return Evaluator(
            episodes, self.observed if observed is None else observed, self.current, self.filters, self.after
        )

    def placed_first(self, first: int) -> Evaluator | None:
        """The same model with a gel candidate placed before the gel effects of `current[first:]` (those
        accepted in this run) instead of after them; None when there are none."""
        run_gel = [link for link in self.current[first:] if link[0].level == "gel"]
        if not run_gel:
            return None
        rest = self.current[:first] + [link for link in self.current[first:] if link[0].level != "gel"]
        return Evaluator(self.episodes, self.observed, rest, self.filters, after=run_gel)

    def stats(self, extra: EffectList = ()) -> Stats:
        fields = self.fields(extra)
        a = np.array([float(np.mean(m * f)) for m, f in zip(self.observed, fields, strict=True)])
        b = np.array([float(np.mean(f * f)) for f in fields])
        return Stats(a, b, self._c)

    def channel_stats(self, extra: EffectList = ()) -> ChannelStats:
        fields = self.fields(extra)
        per = [(m * f).reshape(-1, 3).sum(axis=0) / m.size for m, f in zip(self.observed, fields, strict=True)]
        sq = [(f * f).reshape(-1, 3).sum(axis=0) / f.size for f in fields]
        return ChannelStats(np.array(per), np.array(sq), self._c)


@dataclass(frozen=True)
class CandidateFit:
    """A candidate's fits: per fold (held-out MSE per episode) and on all episodes (the reported params).

    insample_gain: share of the baseline's in-sample MSE the all-episode fit removes; refined: whether
    the folds were refined past their grid start (not when insample_gain shows there is nothing to win).
    """

    name: str
    params: BaseModel
    gain: float
    heldout_mse: np.ndarray
    insample_gain: float
    refined: bool
    evaluations: int
    placed_first: bool = False  # a gel candidate fitted before the gel effects accepted in this run
    pads: np.ndarray | None = None  # (E, 2) each episode's profiled (normal ratio, preload), where fitted with them


def fit_candidate(
    evaluator: Evaluator,
    effect: type[Effect],
    folds: np.ndarray,
    max_evals: int,
    base: Stats,
    screen: float,
    profile: PadProfile | None = None,
) -> CandidateFit:
    """Grid start, then a bounded local search, on all episodes and per fold on its training episodes.

    folds: (E,) fold index of each episode. The grid is evaluated once on every episode and shared:
    each fold picks its start from its own training episodes' numbers. When the all-episode fit removes
    less than `screen` of the baseline's in-sample MSE (`base`: the current model's statistics), its
    held-out gain cannot reach it either, and the folds keep their grid starts (a fraction of the cost).
    `profile`: the held-out episodes' pads are profiled at each fold's params (`fit_with_pads`).
    """
    scales = effect.channel_scales
    space = ParamSpace.of(effect, exclude=scales)
    instance = effect()
    unit_scales = {n: 1.0 for n in scales}
    cache: dict[bytes, Stats | ChannelStats] = {}

    def stats_at(u: np.ndarray) -> Stats | ChannelStats:
        key = np.round(np.clip(u, 0.0, 1.0), 9).tobytes()
        if key not in cache:
            link = [Applied(instance, space.params(u, **unit_scales))]
            cache[key] = evaluator.channel_stats(link) if scales else evaluator.stats(link)
        return cache[key]

    def loss(u: np.ndarray, idx: np.ndarray) -> float:
        s = stats_at(u)
        return float(s.mse(s.gain(idx))[idx].sum() / max(s.c[idx].sum(), 1e-300))

    grid = space.grid()
    for u in grid:
        stats_at(u)

    step = space.grid_step()

    def best(idx: np.ndarray, evals: int, xtol: float) -> np.ndarray:
        """Bounded Nelder-Mead from the best grid point, first simplex one grid step wide: a local search
        that keeps the grid's start (Powell's bounded line search restarts on the whole [0, 1] and misses
        narrow minima such as partial slip's friction coefficient)."""
        u0 = min(grid, key=lambda u: loss(u, idx))
        if space.dim == 0 or evals <= 0:
            return u0
        sign = np.where(u0 + step <= 1.0, 1.0, -1.0)
        simplex = np.vstack([u0, u0 + np.diag(sign * step)])
        res = minimize(
            loss,
            u0,
            args=(idx,),
            method="Nelder-Mead",
            bounds=Bounds(0.0, 1.0),
            options={"maxfev": evals, "xatol": xtol, "fatol": 1e-6, "initial_simplex": simplex},
        )
        return res.x if res.fun <= loss(u0, idx) else u0

    every = np.ones(len(folds), dtype=bool)
    u_all = best(every, max_evals, 1e-3)
    s_all = stats_at(u_all)
    base_sse = float(base.mse(base.gain(every)).sum())
    insample = 1.0 - float(s_all.mse(s_all.gain(every)).sum()) / base_sse if base_sse > 0 else 0.0
    refine = insample >= screen
    heldout = np.empty(len(folds))
    for k in np.unique(folds):
        train, test = folds != k, folds == k
        u_k = best(train, max_evals // 2 if refine else 0, 1e-2)
        s = stats_at(u_k)
        heldout[test] = s.mse(s.gain(train))[test]
        if profile is not None:
            heldout[test] = profile([Applied(instance, space.params(u_k, **unit_scales))], s.gain(train), test)[1]
    if not scales:
        return CandidateFit(effect.name, space.params(u_all), s_all.gain(every), heldout, insample, refine, len(cache))
    params, g = _split_scales(effect, space.params(u_all, **unit_scales), s_all.gain(every))
    return CandidateFit(effect.name, params, g, heldout, insample, refine, len(cache))


class PadProfile:
    """Each episode's best pads within a spread (physics.diagnose.pads) for the model plus a candidate's link
    at a given gain: the coarse grid (its states built once: they serve every round and fold), then a
    pattern search around each episode's best, its step halved at each level."""

    def __init__(self, evaluator: Evaluator, spread: PadSpread) -> None:
        self.evaluator = evaluator
        self.spread = spread
        self.grid = spread.grid()
        self._coarse = [[at_pads(e, *v) for e in evaluator.episodes] for v in self.grid]

    def at(self, values: np.ndarray) -> Evaluator:
        """The evaluator's model with each episode at its pads `values` (E, 2)."""
        return self.evaluator.with_episodes(
            [at_pads(e, *v) for e, v in zip(self.evaluator.episodes, values, strict=True)]
        )

    def __call__(self, link: EffectList, gain: float | np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the best pads (n, 2), their MSE (n,)) of the episodes `idx` selects."""
        rows = np.flatnonzero(idx)
        obs = [self.evaluator.observed[i] for i in rows]

        def mse(eps: list[Episode]) -> np.ndarray:
            return self.evaluator.with_episodes(eps, obs).stats(link).mse(gain)

        errs = np.stack([mse([variant[i] for i in rows]) for variant in self._coarse])  # (V, n)
        k = errs.argmin(axis=0)
        best, err = self.grid[k], errs[k, np.arange(len(rows))]
        for level in range(self.spread.refine):
            centre = best
            for d in self.spread.offsets(level):
                cand = np.clip(centre + d, self.spread.lower, self.spread.upper)
                e = mse([at_pads(self.evaluator.episodes[i], *v) for i, v in zip(rows, cand, strict=True)])
                better = e < err
                best, err = np.where(better[:, None], cand, best), np.where(better, e, err)
        return best, err


#: rounds of the candidate's fit against its pads' profile (a fit at the episodes' current pads, then each
#: episode's best pads at those params), before the last fit, whose held-out episodes are profiled per fold
PAD_ROUNDS = 3


def fit_with_pads(
    evaluator: Evaluator,
    effect: type[Effect],
    folds: np.ndarray,
    max_evals: int,
    base: Stats,
    screen: float,
    spread: PadSpread,
) -> CandidateFit:
    """`fit_candidate` with the rig's pads a nuisance per episode (physics.diagnose.pads): the candidate's params
    and each episode's pads in turn, then the final fit at the profiled pads, its held-out episodes profiled at
    each fold's params (their pads are no more known than the training episodes' were). `base` stays the
    model's: its response does not depend on the pads. A candidate that removes less than `screen` of the
    in-sample error at the episodes' pads is left there (the screen `fit_candidate` applies to its folds):
    the profile is for an effect whose fit the pads' spread spoils, not a search for one in the noise."""
    every = np.ones(len(folds), dtype=bool)
    values = np.array([pads_of(e) for e in evaluator.episodes])
    ev = evaluator
    fit = fit_candidate(ev, effect, folds, max_evals, base, screen)
    if fit.insample_gain < screen:
        return fit
    prof = PadProfile(evaluator, spread)
    for k in range(PAD_ROUNDS):
        fit = fit if k == 0 else fit_candidate(ev, effect, folds, max_evals, base, screen)
        new, _ = prof([Applied(effect(), fit.params)], fit.gain, every)
        if np.allclose(new, values):
            break
        values, ev = new, prof.at(new)
    fit = fit_candidate(ev, effect, folds, max_evals, base, screen, profile=prof)
    return replace(fit, pads=values)


def _split_scales(effect: type[Effect], params: BaseModel, s: np.ndarray) -> tuple[BaseModel, float]:
    """Least-squares channel scales as (params, overall gain): the gain is the in-plane geometric mean (the
    overall scale is the base gain's to carry), the params' scales what is left, within their bounds."""
    g = float(np.sqrt(abs(s[0] * s[1]))) or 1.0
    info = {r["name"]: r for r in param_info(effect.Params)}
    fitted = {
        n: float(np.clip(v / g, info[n]["lower"], info[n]["upper"]))
        for n, v in zip(effect.channel_scales, s, strict=True)
    }
    return effect.Params(**{**params.model_dump(), **fitted}), g


def baseline(evaluator: Evaluator, folds: np.ndarray) -> tuple[Stats, np.ndarray]:
    """The current model with only the gain refitted: (its statistics, held-out MSE per episode)."""
    s = evaluator.stats()
    heldout = np.empty(len(folds))
    for k in np.unique(folds):
        heldout[folds == k] = s.mse(s.gain(folds != k))[folds == k]
    return s, heldout


def group_folds(n: int, k: int, seed: int) -> np.ndarray:
    """Fold index per episode: a seeded permutation dealt round-robin into min(k, n) folds."""
    k = max(2, min(k, n))
    order = np.random.default_rng(seed).permutation(n)
    folds = np.empty(n, dtype=int)
    folds[order] = np.arange(n) % k
    return folds


def chain_sse(evaluator: Evaluator, links: list[Applied]) -> float:
    """In-sample squared error (sum of per-episode MSEs, one gain on all episodes) of the chain `links`."""
    s = Evaluator(evaluator.episodes, evaluator.observed, links, evaluator.filters).stats()
    return float(s.mse(s.gain(np.ones(len(evaluator.episodes), dtype=bool))).sum())


def gel_orders(chain: EffectList, first: int) -> list[list[Applied]]:
    """`chain` with its last link moved to each position among `chain[first:]` that changes the gel order.

    Gel effects do not commute (a saturation before a dilation caps the dilation's shear, after it not),
    and the forward selection appends each new one after the accepted ones, whatever order the sensor
    has. At the wrong position the chain is a structural misfit even at the true params, and the misfit
    looks like a third effect. The appended order comes first (it wins ties).
    """
    links = list(chain)
    new = links.pop()
    if new[0].level != "gel":
        return [list(chain)]
    orders: dict[tuple[str, ...], list[Applied]] = {}
    for p in range(len(links), first - 1, -1):
        cand = [*links[:p], new, *links[p:]]
        orders.setdefault(tuple(e.name for e, _ in cand if e.level == "gel"), cand)
    return list(orders.values())


def refit_chain(
    evaluator: Evaluator, chain: EffectList, refit: Sequence[int], max_evals: int, regrid: Sequence[int] = ()
) -> list[Applied]:
    """Backfitting: the params of `chain[i]`, i in `refit`, refitted one at a time (the others held) on all episodes.

    Greedy forward selection fits each effect once, beside the effects accepted before it; an effect that
    took over part of a later one's signature (stiffening some of coupling's spreading) keeps that share
    once the later effect is on, and the leftover looks like structure a third effect can explain. A bounded
    local search of each accepted effect from its current params (the gain refitted jointly, list order
    kept), in acceptance order, once, re-estimates them the way stepwise regression refits every coefficient;
    for the effect just accepted it restarts its local search with a fresh simplex (a Nelder-Mead in four
    dimensions, the gain's, stalls within `max_evals`). `evaluator` holds the episodes and the filters; its
    chain is not used. The links in `regrid` start from the best of their starting grid and their current
    params (an effect moved to another position in the chain: its params fitted elsewhere are no start).
    """
    out = list(chain)
    for i in refit:
        effect, params = out[i]
        space = ParamSpace.of(type(effect))
        if space.dim == 0 or max_evals <= 0:
            continue
        u0 = space.unit(params)

        def loss(u: np.ndarray, i: int = i, effect: Effect = effect, space: ParamSpace = space) -> float:
            return chain_sse(evaluator, [*out[:i], Applied(effect, space.params(u)), *out[i + 1 :]])

        if i in regrid:
            u0 = min([u0, *space.grid()], key=loss)
        f0 = loss(u0)
        step = space.grid_step()
        sign = np.where(u0 + step <= 1.0, 1.0, -1.0)
        simplex = np.vstack([u0, u0 + np.diag(sign * step)])
        res = minimize(
            loss,
            u0,
            method="Nelder-Mead",
            bounds=Bounds(0.0, 1.0),
            options={"maxfev": max_evals, "xatol": 1e-3, "fatol": 1e-6, "initial_simplex": simplex},
        )
        if res.fun < f0:
            out[i] = Applied(effect, space.params(res.x))
    return out


#: backfitting stops when a pass removes less than this share of the in-sample error, or after MAX_PASSES
CONVERGED = 1e-3
MAX_PASSES = 4


def backfit(evaluator: Evaluator, chain: EffectList, first: int, max_evals: int) -> list[Applied]:
    """The run's effects (`chain[first:]`, the last just accepted) refitted together, the new one at its best position.

    Each order `gel_orders` gives is refitted (another order from the grid for the moved effect) until a
    pass stops paying, and the best in-sample fit is kept (the appended order wins ties): the effects'
    params trade off (coordinate descent), and a fit stopped early leaves a misfit that looks like a
    third effect, or makes the true order look worse than the appended one.
    """
    moved = chain[-1][0].name
    best: tuple[float, list[Applied]] | None = None
    for k, order in enumerate(gel_orders(chain, first)):
        regrid = [] if k == 0 else [next(i for i, (e, _) in enumerate(order) if e.name == moved)]
        out = refit_chain(evaluator, order, range(first, len(order)), max_evals, regrid=regrid)
        err = chain_sse(evaluator, out)
        # one effect has nothing to trade off against: a pass is its whole refit
        for _ in range(MAX_PASSES - 1 if len(order) - first > 1 else 0):
            again = refit_chain(evaluator, out, range(first, len(out)), max_evals)
            new = chain_sse(evaluator, again)
            if new >= err:
                break
            out, gain, err = again, 1.0 - new / err, new
            if gain < CONVERGED:
                break
        if best is None or err < best[0]:
            best = (err, out)
    assert best is not None
    return best[1]
