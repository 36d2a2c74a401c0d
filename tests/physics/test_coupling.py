"""physics.coupling: the compiled per-step coupling equals the numpy formulas it replaced (physics.scene's
conventions), and an episode does not depend on what the reused pybullet client ran before."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from physics import coupling
from physics.environment import Environment
from physics.rotations import matrix_to_quat, rotvec_to_matrix
from physics.scene import SceneConfig, draw_episode
from physics.simulation import simulate_episode
from tests.physics.test_scene import make_tool


def _rot(rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    return rotvec_to_matrix(rng.normal(size=3) * scale)


def _rotvec(r: np.ndarray) -> np.ndarray:
    v = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = np.linalg.norm(v)
    theta = np.arctan2(s, 0.5 * (np.trace(r) - 1.0))
    return v * (theta / s if s > 1e-12 else 1.0)


def _reference_step(pc, rc, vc, wc, hand, prev, tgt, m, c):
    """One internal step in plain numpy, transcribed from physics.scene before the step was compiled
    (docs/decisions.md #25)."""
    p_h, r_h, v_h, w_h = hand
    f_prev, nu_prev = prev
    t_p, t_v, t_r, t_w = tgt
    p_g = pc + rc @ c["p_cg"]
    off = p_g - p_h
    delta = np.concatenate([r_h.T @ off, _rotvec(r_h.T @ (rc @ c["r_cg"]))])
    v_g = vc + np.cross(wc, p_g - pc)
    nu = np.concatenate([r_h.T @ (v_g - v_h - np.cross(w_h, off)), r_h.T @ (wc - w_h)])
    kd_delta = m["K"] @ delta
    if c["implicit"]:
        f_other = m["M_dt"] @ (nu - nu_prev) - f_prev
        nu_next = m["P"] @ nu + m["Q"] @ (f_other - kd_delta)
        f_tool = -kd_delta - m["B"] @ nu_next
    else:
        f_tool = -kd_delta - m["D"] @ nu
    force, torque = r_h @ f_tool[:3], r_h @ f_tool[3:]
    torque_com = torque + np.cross(p_h - pc, force)
    e_r = _rotvec(t_r @ r_h.T)
    acc = (c["kp"] * (t_p - p_h) + c["kd"] * (t_v - v_h) - force + c["ff"]) / c["m"]
    alpha = (c["kr"] * e_r + c["kdr"] * (t_w - w_h) - torque + np.cross(r_h @ c["c_g"], c["ff"])) / c["i"]
    v_h = v_h + c["dt"] * acc
    p_h = p_h + c["dt"] * v_h
    w_h = w_h + c["dt"] * alpha
    r_h = rotvec_to_matrix(w_h * c["dt"]) @ r_h
    return delta, nu, force, torque_com, (p_h, r_h, v_h, w_h), (f_tool, nu)


@pytest.mark.parametrize("implicit", [True, False])
def test_substep_matches_the_numpy_formulas(implicit: bool) -> None:
    rng = np.random.default_rng(3)
    m = {k: rng.normal(size=(6, 6)) for k in ("K", "D", "B", "P", "Q", "M_dt")}
    c = dict(
        p_cg=rng.normal(size=3) * 0.02,
        r_cg=_rot(rng),
        c_g=rng.normal(size=3) * 0.03,
        ff=np.array([0.0, 0.0, 0.4]),
        kp=500.0,
        kd=44.7,
        kr=40.0,
        kdr=1.26,
        m=1.0,
        i=0.01,
        dt=1 / 960,
        implicit=implicit,
    )
    hand = (rng.normal(size=3) * 0.1, _rot(rng), rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.2)
    prev = (rng.normal(size=6), rng.normal(size=6) * 0.01)
    pc, rc = rng.normal(size=3) * 0.1, hand[1] @ _rot(rng, 0.05)
    vc, wc = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.3
    steps = 4
    tg_p, tg_v, tg_w = (rng.normal(size=(steps, 3)) * 0.1 for _ in range(3))
    tg_r = np.stack([hand[1] @ _rot(rng, 0.1) for _ in range(steps)])
    i = 2
    want = _reference_step(pc, rc, vc, wc, hand, prev, (tg_p[i], tg_v[i], tg_r[i], tg_w[i]), m, c)

    st = coupling.pack_state(*hand, *prev)
    tg = coupling.pack_targets(tg_p, tg_v, tg_r, tg_w)
    mats = np.ascontiguousarray(np.stack([m[k] for k in ("K", "D", "B", "P", "Q", "M_dt")]))
    cst = coupling.pack_constants(
        c["p_cg"],
        c["r_cg"],
        c["c_g"],
        c["ff"],
        c["kp"],
        c["kd"],
        c["kr"],
        c["kdr"],
        1 / c["m"],
        1 / c["i"],
        c["dt"],
        implicit,
    )
    rel = np.zeros(12)
    pose = (tuple(pc), tuple(matrix_to_quat(rc)))
    force, torque = coupling.substep(pose, (tuple(vc), tuple(wc)), i, st, tg, mats, cst, rel)

    np.testing.assert_allclose(rel[:6], want[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rel[6:], want[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(force, want[2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(torque, want[3], rtol=1e-9, atol=1e-12)
    p_h, r_h, v_h, w_h = want[4]
    np.testing.assert_allclose(st[0:3], p_h, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st[3:12].reshape(3, 3), r_h, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st[12:15], v_h, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st[15:18], w_h, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st[18:24], want[5][0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st[24:30], want[5][1], rtol=1e-9, atol=1e-12)


def test_episode_bytes_do_not_depend_on_the_previous_episode_in_the_client() -> None:
    """simulate_episode reuses one pybullet client per thread; resetSimulation must leave nothing behind."""
    cfg = SceneConfig()
    crayon, scraper = make_tool("crayon", tip_offset_ratio=0.3), make_tool("scraper")
    env = Environment(table_z=0.01)
    spec = dataclasses.replace(
        draw_episode("crayon", crayon, env, np.random.default_rng(1), cfg), stroke_length=0.01, duration=0.0
    )
    other = dataclasses.replace(
        draw_episode("scraper", scraper, env, np.random.default_rng(2), cfg), stroke_length=0.01, duration=0.0
    )
    first = simulate_episode(crayon, spec, cfg)
    simulate_episode(scraper, other, cfg)
    again = simulate_episode(crayon, spec, cfg)
    for name, a in {**first.frame_arrays(), **first.contact_arrays()}.items():
        assert a.tobytes() == getattr(again, name).tobytes(), name
