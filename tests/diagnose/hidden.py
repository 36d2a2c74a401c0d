"""Hidden worlds for the diagnose acceptance tests: synthetic episodes with one planted effect.

Everything here is written from the physical description of each effect (docs/design.md 5.3 and the one-line
forms of `scf effects show NAME`), deliberately WITHOUT reading or importing the library's effect code
(`physics.effects.*` formulas) or anything of `physics.diagnose`: if the library and these generators
agree, it is because both follow the physics, not because one copies the other. Only the data types
(`SensorState`, `PadModel`) and the marker layout constants are shared.

A world is a recording session of `n_episodes` grasps at 30 Hz. Each episode: >= 8 approach frames at
rest (pressure = the preload share, no traction), a press that creates a localized elliptic contact patch
(centre, size and orientation differ by episode; the rest of the pad keeps only the preload share), a
hold, a drag with shear of varying direction and size (sometimes with a twist), a hold, a release, then
a few lift frames at rest. The base response is the linear model u = tau / k_t, e = p / k_n; the
"measured" field is GAIN * planted(base) + N(0, SIGMA^2) iid on every channel.

Styles: "sharp" (piecewise-linear load keyframes, small patches), "broad" (large patches, stronger drags:
a Cattaneo-Mindlin slip needs F_t a good fraction of mu F_n), "smooth" (slow smooth loads on large
patches: a short-time-constant standard linear solid there is indistinguishable from a Kelvin-Voigt lag),
"drag" (the sharp keyframes with drags strong enough that a physical friction coefficient, 0.3-1.5, slips).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from physics.pads import COLS, MARKERS, PADS, PITCH, ROWS, PadModel
from physics.sensor_state import SensorState

FPS = 30.0
SIGMA = 2e-5  # m, tracking noise on every channel
GAIN = 1.1  # global camera gain of the hidden world (the engine refits one global gain)
PAD = PadModel.from_overall(stiffness=1450.0, damping=2.0, normal_ratio=4.0, preload=3.5, half_gap=0.005)
K_T, K_N = PAD.k_t, PAD.k_n
P_REST = PAD.preload / MARKERS  # N per marker at rest
CATEGORIES = ("scraper", "spatula", "knife")


# --- marker geometry, computed here rather than imported ---------------------------------------
def _grid() -> np.ndarray:
    """(63, 2) marker coordinates along (e1, e2), m; index = row * COLS + col, centred on the pad."""
    idx = np.arange(ROWS * COLS)
    row, col = idx // COLS, idx % COLS
    return np.stack([(col - (COLS - 1) / 2.0) * PITCH, (row - (ROWS - 1) / 2.0) * PITCH], axis=1)


GRID = _grid()
ROW = np.arange(MARKERS) // COLS
COL = np.arange(MARKERS) % COLS


@dataclass(frozen=True)
class Loads:
    """One episode's load history (what the sensor state is built from)."""

    t: np.ndarray  # (T,) s
    session_time: np.ndarray  # (T,) s
    pressure: np.ndarray  # (T, 2, 63) N
    traction: np.ndarray  # (T, 2, 63, 2) N
    phase: np.ndarray  # (T,) int8

    @property
    def frames(self) -> int:
        return int(self.t.shape[0])

    def state(self, seed: int = 0) -> SensorState:
        u = self.traction / K_T
        slip = np.gradient(u, self.t, axis=0) if self.frames > 1 else np.zeros_like(u)
        return SensorState(
            t=self.t,
            session_time=self.session_time,
            pressure=self.pressure,
            traction=self.traction,
            slip_velocity=slip,
            phase=self.phase,
            pad=PAD,
            rng=np.random.default_rng(seed),
        )


# --- load trajectories ---------------------------------------------------------------------------
STYLES: dict[str, dict[str, Any]] = {
    "sharp": {"sigma": (0.004, 0.006), "depth": (0.3e-3, 1.0e-3), "shear": (0.2e-3, 0.7e-3)},
    "strong": {"sigma": (0.004, 0.006), "depth": (0.5e-3, 1.2e-3), "shear": (0.4e-3, 0.8e-3)},
    "broad": {"sigma": (0.005, 0.006), "depth": (0.25e-3, 0.5e-3), "shear": (0.5e-3, 0.8e-3)},
    "smooth": {"sigma": (0.004, 0.006), "depth": (0.5e-3, 1.0e-3), "shear": (0.5e-3, 0.8e-3)},
    # scraping drags: F_t / F_n up to ~0.3-0.6 at the drag's peak (the preload dominates F_n), the range where
    # a friction coefficient of 0.3-1.5 lets the rim of the patch slip; "broad" stays below 0.05
    "drag": {"sigma": (0.004, 0.006), "depth": (0.3e-3, 0.6e-3), "shear": (1.5e-3, 3.0e-3)},
}


def _patch(rng: np.random.Generator, centre: np.ndarray, sigma: tuple[float, float]) -> np.ndarray:
    """Elliptic Gaussian weight (63,), peak 1, exactly 0 outside the patch (weight < 0.05)."""
    sx, sy = rng.uniform(*sigma, size=2)
    ang = rng.uniform(0.0, np.pi)
    d = GRID - centre
    c, s = np.cos(ang), np.sin(ang)
    d1, d2 = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    w = np.exp(-0.5 * ((d1 / sx) ** 2 + (d2 / sy) ** 2))
    w = w / w.max()
    w[w < 0.05] = 0.0
    return w


def _sharp_profiles(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piecewise-linear normal (Nc,), shear (Nc, 2) and twist (Nc,) profiles, peak ~1, over the contact frames."""
    keys: list[tuple[int, float, float, float, float]] = [(0, 0.0, 0.0, 0.0, 0.0)]  # frame, N, Sx, Sy, twist

    def add(dt: int, n: float, sx: float, sy: float, tw: float) -> None:
        keys.append((keys[-1][0] + int(dt), n, sx, sy, tw))

    add(rng.integers(3, 7), 1.0, 0.0, 0.0, 0.0)  # press
    add(rng.integers(3, 7), 1.0, 0.0, 0.0, 0.0)  # hold
    twist = rng.random() < 0.5
    for _ in range(rng.integers(3, 6)):  # drag: shear of varying direction and size
        mag, ang = rng.uniform(0.5, 1.0), rng.uniform(0.0, 2 * np.pi)
        tw = rng.uniform(-1.0, 1.0) if twist else 0.0
        add(rng.integers(4, 8), rng.uniform(0.8, 1.2), mag * np.cos(ang), mag * np.sin(ang), tw)
    last = keys[-1]
    add(rng.integers(4, 7), *last[1:])  # hold the drag
    add(rng.integers(3, 6), rng.uniform(0.8, 1.0), 0.0, 0.0, 0.0)  # shear off
    add(rng.integers(3, 7), 0.0, 0.0, 0.0, 0.0)  # release
    k = np.array(keys, dtype=float)
    frames = np.arange(int(k[-1, 0]) + 1)
    prof = [np.interp(frames, k[:, 0], k[:, j]) for j in range(1, 5)]
    return prof[0], np.stack([prof[1], prof[2]], axis=1), prof[3]


def _smooth_profiles(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow smooth profiles: a raised-cosine press, a windowed 1-2 cycle sinusoidal drag, no twist."""
    nc = int(rng.integers(44, 56))
    s = np.linspace(0.0, 1.0, nc)
    window = np.sin(np.pi * s) ** 2
    normal = window * (1.0 + 0.2 * np.sin(2 * np.pi * s * rng.uniform(1.0, 2.0) + rng.uniform(0, 2 * np.pi)))
    shear = np.zeros((nc, 2))
    for j in range(2):
        cycles = rng.uniform(0.7, 1.4)
        shear[:, j] = window * rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * cycles * s + rng.uniform(0, 2 * np.pi))
    return normal / normal.max(), shear, np.zeros(nc)


def episode_loads(rng: np.random.Generator, style: str, session_start: float) -> Loads:
    cfg = STYLES[style]
    normal, shear, twist = (_smooth_profiles if style == "smooth" else _sharp_profiles)(rng)
    n_app, n_lift = int(rng.integers(8, 10)), int(rng.integers(3, 5))
    nc = normal.shape[0]
    n = n_app + nc + n_lift
    t = np.arange(n) / FPS
    phase = np.full(n, 1, np.int8)
    phase[:n_app] = 0
    phase[n_app + nc :] = 2
    pressure = np.full((n, PADS, MARKERS), P_REST)
    traction = np.zeros((n, PADS, MARKERS, 2))
    centre0 = np.array([rng.uniform(-0.003, 0.003), rng.uniform(-0.002, 0.002)])
    depth, shear_amp = rng.uniform(*cfg["depth"]), rng.uniform(*cfg["shear"])
    twist_amp = rng.uniform(0.05e-3, 0.15e-3)
    sl = slice(n_app, n_app + nc)
    for pad in range(PADS):
        centre = centre0 + (rng.uniform(-0.0015, 0.0015, size=2) if pad else 0.0)
        w = _patch(rng, centre, cfg["sigma"])
        scale = 1.0 if pad == 0 else rng.uniform(0.8, 1.2)
        flip = np.array([1.0, 1.0]) if pad == 0 else np.array([-1.0, 1.0])  # pad 1's e1 is -x
        pressure[sl, pad] += scale * K_N * depth * normal[:, None] * w[None]
        traction[sl, pad] += scale * K_T * shear_amp * (shear * flip)[:, None, :] * w[None, :, None]
        d = GRID - centre
        perp = np.stack([-d[:, 1], d[:, 0]], axis=1) / 0.003
        traction[sl, pad] += scale * K_T * twist_amp * twist[:, None, None] * (w[:, None] * perp)[None]
    return Loads(t=t, session_time=session_start + t, pressure=pressure, traction=traction, phase=phase)


def session(
    seed: int, style: str = "sharp", n_episodes: int | None = None, gap: tuple[float, float] = (20.0, 60.0)
) -> list[Loads]:
    """A recording session: episodes one after the other, `gap` s (uniform range) between them."""
    rng = np.random.default_rng([seed, 7001, list(STYLES).index(style)])
    count = int(rng.integers(10, 15)) if n_episodes is None else n_episodes
    out, start = [], float(rng.uniform(5.0, 30.0))
    for _ in range(count):
        ep = episode_loads(rng, style, start)
        out.append(ep)
        start = float(ep.session_time[-1]) + float(rng.uniform(*gap))
    return out


def base_field(ld: Loads) -> np.ndarray:
    """Linear stick model (T, 2, 63, 3): u = tau / k_t, e = p / k_n."""
    return np.concatenate([ld.traction / K_T, (ld.pressure / K_N)[..., None]], axis=-1)


# --- the planted effects, from their physical descriptions ---------------------------------------
def _pressure_centre(p: np.ndarray) -> np.ndarray:
    """Pressure-weighted centre of the positive pressure (T, 2, 2); the pad centre where nothing presses."""
    w = np.clip(p, 0.0, None)
    tot = w.sum(axis=-1)
    num = np.einsum("tsm,mk->tsk", w, GRID)
    out = np.zeros(num.shape)
    ok = tot > 0
    out[ok] = num[ok] / tot[ok][:, None]
    return out


def stiffening(field: np.ndarray, ld: Loads, u_max: float, e_max: float) -> np.ndarray:
    """Strain stiffening: shear magnitude |u| -> u_max tanh(|u|/u_max) (direction kept); depth change likewise."""
    out = field.copy()
    mag = np.hypot(field[..., 0], field[..., 1])
    factor = np.ones_like(mag)
    nz = mag > 0
    factor[nz] = u_max * np.tanh(mag[nz] / u_max) / mag[nz]
    out[..., :2] = field[..., :2] * factor[..., None]
    e0 = field[0, :, :, 2]
    out[..., 2] = e0 + e_max * np.tanh((field[..., 2] - e0) / e_max)
    return out


def _relaxing_part(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """Solution y of tau y' + y = x, x linear between frames, y(t0) = x(t0) (relaxed at the start).

    Over a step h with slope s = dx/h: y1 = x1 - s tau + (y0 - x0 + s tau) exp(-h / tau).
    """
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, x.shape[0]):
        h = t[k] - t[k - 1]
        slope = (x[k] - x[k - 1]) / h
        y[k] = x[k] - slope * tau + (y[k - 1] - x[k - 1] + slope * tau) * np.exp(-h / tau)
    return y


def viscoelastic(field: np.ndarray, ld: Loads, g: float, tau_r: float) -> np.ndarray:
    """Standard linear solid: a fraction g of the response relaxes in with time constant tau_r (all channels)."""
    return (1.0 - g) * field + g * _relaxing_part(field, ld.t, tau_r)


def _time_derivative(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Central differences inside, one-sided first-order differences at the two ends."""
    d = np.empty_like(x)
    d[1:-1] = (x[2:] - x[:-2]) / (t[2:] - t[:-2])[(...,) + (None,) * (x.ndim - 1)]
    d[0] = (x[1] - x[0]) / (t[1] - t[0])
    d[-1] = (x[-1] - x[-2]) / (t[-1] - t[-2])
    return d


def hysteresis(field: np.ndarray, ld: Loads, c: float) -> np.ndarray:
    """Kelvin-Voigt lag: u -> u - c du/dt on every channel."""
    return field - c * _time_derivative(field, ld.t)


def partial_slip(field: np.ndarray, ld: Loads, mu: float) -> np.ndarray:
    """Cattaneo-Mindlin: patch markers beyond the stick radius a (1 - F_t/(mu F_n))^(1/3) sit at mu p / k_t."""
    out = field.copy()
    for k in range(ld.frames):
        for s in range(PADS):
            p, tau = ld.pressure[k, s], ld.traction[k, s]
            patch = p > 0
            if not patch.any():
                continue
            ft_vec = tau.sum(axis=0)
            ft, fn = float(np.hypot(*ft_vec)), float(p[patch].sum())
            if ft <= 0 or fn <= 0:
                continue
            centre = (p[patch, None] * GRID[patch]).sum(axis=0) / p[patch].sum()
            r = np.hypot(*(GRID - centre).T)
            a = r[patch].max() + PITCH / 2
            ratio = min(max(ft / (mu * fn), 0.0), 1.0)
            c = a * (1.0 - ratio) ** (1.0 / 3.0)
            slip = patch & (r >= c)
            out[k, s, slip, :2] = (mu * p[slip] / K_T)[:, None] * (ft_vec / ft)[None]
    return out


def _coupling_kernel(ell: float) -> np.ndarray:
    d = GRID[:, None, :] - GRID[None, :, :]
    r = np.hypot(d[..., 0], d[..., 1])
    k = np.zeros_like(r)
    off = r > 0
    k[off] = np.exp(-r[off] / ell) / r[off]
    return k / k.sum(axis=1, keepdims=True)


def coupling(field: np.ndarray, ld: Loads, w: float, ell: float) -> np.ndarray:
    """Elastomer coupling: each marker mixes a fraction w of its neighbours' field, weights exp(-r/ell)/r."""
    kern = _coupling_kernel(ell)
    return (1.0 - w) * field + w * np.einsum("ij,tsjc->tsic", kern, field)


def dilation(field: np.ndarray, ld: Loads, nu_eff: float, ell_d: float) -> np.ndarray:
    """Poisson dilation: outward radial shear nu_eff (p - p_rest)/k_t (1 - exp(-r/ell_d)) from the contact centre."""
    out = field.copy()
    centre = _pressure_centre(ld.pressure)  # (T, 2, 2)
    d = GRID[None, None] - centre[:, :, None, :]
    r = np.hypot(d[..., 0], d[..., 1])
    rhat = np.zeros_like(d)
    nz = r > 0
    rhat[nz] = d[nz] / r[nz][:, None]
    dp = ld.pressure - ld.pressure[0]
    out[..., :2] += (nu_eff * dp / K_T * (1.0 - np.exp(-r / ell_d)))[..., None] * rhat
    return out


def _edge_distance() -> np.ndarray:
    """Distance of each marker to the pad border: steps to the outermost row/column times the pitch + half a pitch."""
    steps = np.minimum.reduce([ROW, ROWS - 1 - ROW, COL, COLS - 1 - COL])
    return steps * PITCH + PITCH / 2


def edge_clamp(field: np.ndarray, ld: Loads, ell_b: float) -> np.ndarray:
    """The frame holds the border: shear and depth change scaled by 1 - exp(-d_edge / ell_b)."""
    f = 1.0 - np.exp(-_edge_distance() / ell_b)  # (63,)
    out = field.copy()
    out[..., :2] = field[..., :2] * f[None, None, :, None]
    e0 = field[0, :, :, 2]
    out[..., 2] = e0 + (field[..., 2] - e0) * f[None, None, :]
    return out


def gain(field: np.ndarray, ld: Loads, s_x: float, s_y: float, s_z: float, theta: float) -> np.ndarray:
    """Camera gain: shear rotated by theta then scaled per axis; depth scaled by s_z."""
    c, s = np.cos(theta), np.sin(theta)
    ux, uy = field[..., 0], field[..., 1]
    out = field.copy()
    out[..., 0] = s_x * (c * ux - s * uy)
    out[..., 1] = s_y * (s * ux + c * uy)
    out[..., 2] = s_z * field[..., 2]
    return out


def drift(
    field: np.ndarray,
    ld: Loads,
    gain_rate: float,
    offset_rate_x: float = 0.0,
    offset_rate_y: float = 0.0,
    offset_rate_z: float = 0.0,
) -> np.ndarray:
    """Camera drift over the session: gain 1 + gain_rate t_s and an offset growing at (b_x, b_y, b_z) m/s."""
    ts = ld.session_time[:, None, None, None]
    return (1.0 + gain_rate * ts) * field + ts * np.array([offset_rate_x, offset_rate_y, offset_rate_z])


def load_anisotropy(field: np.ndarray, ld: Loads, k: float) -> np.ndarray:
    """Not in the library: shear gain along e1 is 1 + k L, along e2 1 / (1 + k L), L = |(tau, p - p_rest)|."""
    load = np.sqrt((ld.traction**2).sum(axis=-1) + (ld.pressure - ld.pressure[0]) ** 2)
    out = field.copy()
    out[..., 0] = field[..., 0] * (1.0 + k * load)
    out[..., 1] = field[..., 1] / (1.0 + k * load)
    return out


EffectFn = Callable[..., np.ndarray]
EFFECTS: dict[str, tuple[str, EffectFn]] = {
    "stiffening": ("gel", stiffening),
    "viscoelastic": ("gel", viscoelastic),
    "hysteresis": ("gel", hysteresis),
    "partial-slip": ("gel", partial_slip),
    "coupling": ("gel", coupling),
    "dilation": ("gel", dilation),
    "edge-clamp": ("gel", edge_clamp),
    "load-anisotropy": ("gel", load_anisotropy),
    "gain": ("camera", gain),
    "drift": ("camera", drift),
}

Planted = Sequence[tuple[str, Mapping[str, float]]]


def planted_field(ld: Loads, planted: Planted) -> np.ndarray:
    """Noise-free camera field GAIN * planted(base): gel effects in order, then camera effects in order."""
    f = base_field(ld)
    for level in ("gel", "camera"):
        for name, params in planted:
            lv, fn = EFFECTS[name]
            if lv == level:
                f = fn(f, ld, **params)
    return GAIN * f


# --- the worlds the tests use --------------------------------------------------------------------
#: name -> planted effects, episode style and session gaps. Amplitudes are chosen so that the planted
#: effect's RMS contribution (after refitting one global gain, rest reference removed) is 2-3 sigma.
WORLDS: dict[str, dict[str, Any]] = {
    "stiffening": {"planted": [("stiffening", {"u_max": 3.0e-4, "e_max": 3.0e-4})], "style": "strong"},
    "viscoelastic": {"planted": [("viscoelastic", {"g": 0.6, "tau_r": 0.3})], "style": "sharp"},
    "hysteresis": {"planted": [("hysteresis", {"c": 0.06})], "style": "sharp"},
    "partial-slip": {"planted": [("partial-slip", {"mu": 0.1})], "style": "broad"},
    "coupling": {"planted": [("coupling", {"w": 0.7, "ell": 0.004})], "style": "strong"},
    "dilation": {"planted": [("dilation", {"nu_eff": 0.07, "ell_d": 0.002})], "style": "sharp"},
    "edge-clamp": {"planted": [("edge-clamp", {"ell_b": 0.002})], "style": "strong"},
    # a long session (about 6-7 h): the gain falls by about 70 % over it
    "drift": {"planted": [("drift", {"gain_rate": -3e-5})], "style": "sharp", "gap": (1800.0, 2400.0)},
    "gain": {"planted": [("gain", {"s_x": 1.5, "s_y": 0.7, "s_z": 1.0, "theta": 0.3})], "style": "strong"},
    "load-anisotropy": {"planted": [("load-anisotropy", {"k": 38.0})], "style": "sharp"},
    # short-tau standard linear solid on slow smooth loads: u - g tau_r du/dt to first order
    "confusable": {"planted": [("viscoelastic", {"g": 0.9, "tau_r": 0.03})], "style": "smooth"},
    "null": {"planted": [], "style": "sharp", "n_episodes": 6},
}


@dataclass(frozen=True)
class HiddenEpisode:
    name: str
    category: str
    loads: Loads
    measured: np.ndarray  # (T, 2, 63, 3) m, what the camera reports

    def state(self, seed: int = 0) -> SensorState:
        return self.loads.state(seed)


def make_world(world: str, seed: int, sigma: float = SIGMA, **overrides: Any) -> list[HiddenEpisode]:
    """The episodes of a named world (see WORLDS) for one seed; reproducible."""
    spec = {**WORLDS[world], **overrides}
    loads = session(seed, spec["style"], spec.get("n_episodes"), spec.get("gap", (20.0, 60.0)))
    noise = np.random.default_rng([seed, 7002])
    out = []
    for i, ld in enumerate(loads):
        clean = planted_field(ld, spec["planted"])
        measured = clean + sigma * noise.standard_normal(clean.shape)
        out.append(HiddenEpisode(f"ep{i}", CATEGORIES[i % len(CATEGORIES)], ld, measured))
    return out


# --- diagnostics of the generator itself -------------------------------------------------------
def _rest_removed(x: np.ndarray, phase: np.ndarray) -> np.ndarray:
    return x - x[phase == 0].mean(axis=0, keepdims=True)


def contribution(world: str, seed: int, **overrides: Any) -> dict[str, float]:
    """RMS of the planted effect over all values, in sigma: after rest removal and one refitted global gain.

    Also the RMS of the base field itself and the RMS before the gain refit, for reference.
    """
    spec = {**WORLDS[world], **overrides}
    loads = session(seed, spec["style"], spec.get("n_episodes"), spec.get("gap", (20.0, 60.0)))
    meas, base = [], []
    for ld in loads:
        meas.append(_rest_removed(planted_field(ld, spec["planted"]), ld.phase).ravel())
        base.append(_rest_removed(base_field(ld), ld.phase).ravel())
    m, b = np.concatenate(meas), np.concatenate(base)
    g_hat = float(m @ b / (b @ b))
    return {
        "rms_over_sigma": float(np.sqrt(np.mean((m - g_hat * b) ** 2)) / SIGMA),
        "rms_no_refit_over_sigma": float(np.sqrt(np.mean((m - GAIN * b) ** 2)) / SIGMA),
        "base_rms": float(np.sqrt(np.mean(b**2))),
        "gain_refit": g_hat,
        "values": int(m.size),
    }
