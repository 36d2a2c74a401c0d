"""An effect's parameters as a unit cube the fitter searches, from the bounds its Params model declares."""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel
from scipy.stats import qmc

from physics.effects.base import Effect, param_info

#: bounds spanning at least this ratio (both positive) are searched on a log scale
LOG_RATIO = 20.0
#: a physical quantity bounded below by 0 is searched on hi (R^u - 1) / (R - 1): log-like from hi/R up
#: (a lag of 0.03 s in [0, 1] s sits at u = 0.5, not in the first grid cell)
ZERO_RATIO = 1000.0

#: points per axis of the 2-D starting grid. Two params of one effect often trade off along a narrow valley
#: (dilation's nu_eff against ell_d: the same outward shear from a small coefficient that saturates within
#: a few mm or a larger one that builds up over the whole pad); a grid cell wider than the valley starts the
#: local search on the wrong side of the ridge, where it ends on a bound (docs/decisions.md 43)
GRID_2D = 9


def name_seed(name: str, salt: int = 0) -> int:
    """A seed from an effect's name, so nothing depends on the order effects are listed in."""
    return (zlib.crc32(name.encode()) + 7919 * salt) % (2**32)


@dataclass(frozen=True)
class ParamSpace:
    """The bounded float parameters of one effect, mapped to [0, 1]^d (log-scaled where the range is wide)."""

    effect: type[Effect]
    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    log: np.ndarray
    expo: np.ndarray  # zero lower bound, physical unit: the log-like map above

    @classmethod
    def of(cls, effect: type[Effect], exclude: tuple[str, ...] = ()) -> ParamSpace:
        """`exclude`: params held at their defaults (those the fitter solves in closed form)."""
        rows = [
            r
            for r in param_info(effect.Params)
            if r["name"] not in exclude and r["type"] == "float" and r["lower"] is not None and r["upper"] is not None
        ]
        lo = np.array([float(r["lower"]) for r in rows])
        hi = np.array([float(r["upper"]) for r in rows])
        log = (lo > 0) & (hi / np.where(lo > 0, lo, 1.0) >= LOG_RATIO)
        expo = (lo == 0) & (hi > 0) & np.array([r["unit"] not in ("", "1") for r in rows], dtype=bool)
        return cls(effect, tuple(r["name"] for r in rows), lo, hi, log, expo)

    @property
    def dim(self) -> int:
        return len(self.names)

    def values(self, u: np.ndarray) -> np.ndarray:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        lin = self.lower + u * (self.upper - self.lower)
        with np.errstate(divide="ignore", invalid="ignore"):
            geo = np.exp(
                np.log(np.where(self.log, self.lower, 1.0))
                + u * np.log(np.where(self.log, self.upper / self.lower, 1.0))
            )
        expo = self.upper * np.expm1(u * np.log(ZERO_RATIO)) / (ZERO_RATIO - 1.0)
        out = np.where(self.log, geo, np.where(self.expo, expo, lin))
        return np.clip(out, self.lower, self.upper)  # exp/log round-off at the bounds

    def params(self, u: np.ndarray, **fixed: float) -> BaseModel:
        return self.effect.Params(**dict(zip(self.names, map(float, self.values(u)), strict=True)), **fixed)

    def unit(self, params: BaseModel) -> np.ndarray:
        """The inverse of `params`: a Params instance's position in the cube."""
        v = np.array([float(getattr(params, n)) for n in self.names])
        with np.errstate(divide="ignore", invalid="ignore"):
            lin = (v - self.lower) / (self.upper - self.lower)
            geo = np.log(v / self.lower) / np.log(self.upper / self.lower)
            expo = np.log1p(v * (ZERO_RATIO - 1.0) / self.upper) / np.log(ZERO_RATIO)
        return np.clip(np.where(self.log, geo, np.where(self.expo, expo, lin)), 0.0, 1.0)

    def grid_step(self) -> float:
        """Spacing of the starting grid, in the cube: the local search's first step."""
        return {0: 0.0, 1: 1.0 / 12, 2: 1.0 / (GRID_2D - 1)}.get(self.dim, 32 ** (-1.0 / max(self.dim, 1)))

    def grid(self) -> np.ndarray:
        """Starting points: a regular grid in 1-2 dims, a scrambled Sobol set above; the default params too."""
        d = self.dim
        if d == 0:
            return np.zeros((1, 0))
        if d == 1:
            pts = np.linspace(0.0, 1.0, 13)[:, None]
        elif d == 2:
            g = np.linspace(0.0, 1.0, GRID_2D)
            pts = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        else:
            pts = qmc.Sobol(d, scramble=True, seed=name_seed(self.effect.name)).random(32)
        return np.vstack([pts, self.unit(self.effect.Params())[None]])
