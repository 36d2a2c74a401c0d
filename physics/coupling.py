"""The per-internal-step arithmetic of the scene's hand-pad-tool coupling, compiled with numba.

physics.scene steps pybullet at 960 Hz and re-applies the pad wrench at every step; between two
stepSimulation calls it has to turn the tool's COM state into delta / delta_dot, solve the backward-Euler
coupling and integrate the virtual hand. Written with numpy that was ~60 small-array calls per step, four
times the cost of the step itself (bench/README.md); here it is one compiled call per step, so a
step costs the four pybullet calls, this call and stepSimulation.

Packed layouts (one array each, so the compiled call takes few arguments; numba's dispatch costs per argument):
- hand state `st` (30): p_h 0:3, R_h 3:12 (row-major), v_h 12:15, w_h 15:18, f_prev 18:24, nu_prev 24:30
- targets `tg` (steps + 1, 18) per internal step: p 0:3, v 3:6, R 6:15 (row-major), w 15:18
- matrices `mats` (6, 6, 6): K, D, B = D + dt K, P = A^-1 M, Q = dt A^-1, M / dt (A = M + dt B)
- constants `cst` (26): p_cg 0:3, R_cg 3:12, c_g 12:15, ff_force 15:18, kp, kd, kr, kdr, 1/m, 1/I, dt, implicit
- the relative state `rel` (12): delta 0:6, delta_dot 6:12 (the last _relative / _substep writes it)
Conventions are physics.scene's (module docstring there).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ST_SIZE, TG_SIZE, CST_SIZE = 30, 18, 26
K, D, B, P, Q, M_DT = range(6)


def pack_targets(p: np.ndarray, v: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.concatenate([p, v, r.reshape(len(r), 9), w], axis=1))


def pack_state(
    p_h: np.ndarray, r_h: np.ndarray, v_h: np.ndarray, w_h: np.ndarray, f_prev: np.ndarray, nu_prev: np.ndarray
) -> np.ndarray:
    return np.concatenate([p_h, r_h.reshape(9), v_h, w_h, f_prev, nu_prev]).astype(np.float64)


def pack_constants(
    p_cg: np.ndarray,
    r_cg: np.ndarray,
    c_g: np.ndarray,
    ff_force: np.ndarray,
    kp: float,
    kd: float,
    kr: float,
    kdr: float,
    inv_m: float,
    inv_i: float,
    dt: float,
    implicit: bool,
) -> np.ndarray:
    return np.concatenate(
        [p_cg, r_cg.reshape(9), c_g, ff_force, [kp, kd, kr, kdr, inv_m, inv_i, dt, 1.0 if implicit else 0.0]]
    ).astype(np.float64)


@njit(cache=True, inline="always")
def _matvec3(m: np.ndarray, o: int, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(3x3 row-major at m[o:o+9]) @ (x, y, z)."""
    return (
        m[o] * x + m[o + 1] * y + m[o + 2] * z,
        m[o + 3] * x + m[o + 4] * y + m[o + 5] * z,
        m[o + 6] * x + m[o + 7] * y + m[o + 8] * z,
    )


@njit(cache=True, inline="always")
def _rotvec(
    r00: float, r01: float, r02: float, r10: float, r11: float, r12: float, r20: float, r21: float, r22: float
) -> tuple[float, float, float]:
    """Rotation vector of a rotation matrix (angle < pi)."""
    vx, vy, vz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    theta = math.atan2(s, 0.5 * (r00 + r11 + r22 - 1.0))
    k = theta / s if s > 1e-12 else 1.0
    return vx * k, vy * k, vz * k


@njit(cache=True)
def relative(pose: tuple, vel: tuple, st: np.ndarray, cst: np.ndarray, rel: np.ndarray) -> tuple[float, float]:
    """delta and delta_dot into rel from pybullet's COM state (pose, velocity tuples) and the hand state;
    returns (|delta translation|, |delta rotation|) for the caller's range check (NaN if delta is not finite)."""
    (px, py, pz), (qx, qy, qz, qw) = pose
    (vx, vy, vz), (wx, wy, wz) = vel
    # R_c from the quaternion
    rc = np.empty(9)
    rc[0], rc[1], rc[2] = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)
    rc[3], rc[4], rc[5] = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)
    rc[6], rc[7], rc[8] = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)
    # the tool's grasp frame: p_g = p_c + R_c p_cg, R_g = R_c R_cg
    ax, ay, az = _matvec3(rc, 0, cst[0], cst[1], cst[2])
    gx, gy, gz = px + ax, py + ay, pz + az
    rg = np.empty(9)
    for i in range(3):
        for j in range(3):
            rg[3 * i + j] = rc[3 * i] * cst[3 + j] + rc[3 * i + 1] * cst[6 + j] + rc[3 * i + 2] * cst[9 + j]
    # relative rotation R_h^T R_g
    m = np.empty(9)
    for i in range(3):
        for j in range(3):
            m[3 * i + j] = st[3 + i] * rg[j] + st[6 + i] * rg[3 + j] + st[9 + i] * rg[6 + j]
    ox, oy, oz = gx - st[0], gy - st[1], gz - st[2]
    # R_h^T applied to a vector: rows of R_h^T are the columns of R_h
    for i in range(3):
        rel[i] = st[3 + i] * ox + st[6 + i] * oy + st[9 + i] * oz
    rel[3], rel[4], rel[5] = _rotvec(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8])
    # velocity of the grasp point: v_c + w_c x (p_g - p_c), relative to the hand's motion at that point
    vgx, vgy, vgz = vx + (wy * az - wz * ay), vy + (wz * ax - wx * az), vz + (wx * ay - wy * ax)
    hwx, hwy, hwz = st[15], st[16], st[17]
    dvx = vgx - st[12] - (hwy * oz - hwz * oy)
    dvy = vgy - st[13] - (hwz * ox - hwx * oz)
    dvz = vgz - st[14] - (hwx * oy - hwy * ox)
    dwx, dwy, dwz = wx - hwx, wy - hwy, wz - hwz
    for i in range(3):
        rel[6 + i] = st[3 + i] * dvx + st[6 + i] * dvy + st[9 + i] * dvz
        rel[9 + i] = st[3 + i] * dwx + st[6 + i] * dwy + st[9 + i] * dwz
    return (
        math.sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]),
        math.sqrt(rel[3] * rel[3] + rel[4] * rel[4] + rel[5] * rel[5]),
    )


@njit(cache=True)
def substep(
    pose: tuple, vel: tuple, i: int, st: np.ndarray, tg: np.ndarray, mats: np.ndarray, cst: np.ndarray, rel: np.ndarray
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """One internal step before stepSimulation: the pad wrench on the tool (world force at the COM, world torque
    about the COM), and the hand integrated over dt under its impedance and the reaction. Updates st and rel."""
    relative(pose, vel, st, cst, rel)
    f = np.empty(6)
    kd_delta = np.empty(6)
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += mats[K, a, b] * rel[b]
        kd_delta[a] = s
    if cst[25] > 0.5:  # backward Euler on the relative motion (physics.simulation._setup)
        rhs = np.empty(6)
        for a in range(6):
            s = 0.0
            for b in range(6):
                s += mats[M_DT, a, b] * (rel[6 + b] - st[24 + b])
            rhs[a] = s - st[18 + a] - kd_delta[a]
        nu_next = np.empty(6)
        for a in range(6):
            s = 0.0
            for b in range(6):
                s += mats[P, a, b] * rel[6 + b] + mats[Q, a, b] * rhs[b]
            nu_next[a] = s
        for a in range(6):
            s = 0.0
            for b in range(6):
                s += mats[B, a, b] * nu_next[b]
            f[a] = -kd_delta[a] - s
    else:
        for a in range(6):
            s = 0.0
            for b in range(6):
                s += mats[D, a, b] * rel[6 + b]
            f[a] = -kd_delta[a] - s
    for a in range(6):
        st[18 + a] = f[a]
        st[24 + a] = rel[6 + a]
    fx, fy, fz = _matvec3(st, 3, f[0], f[1], f[2])
    tx, ty, tz = _matvec3(st, 3, f[3], f[4], f[5])  # about the hand's G origin
    # moment transferred to the COM, where pybullet applies the force
    (px, py, pz), _ = pose
    lx, ly, lz = st[0] - px, st[1] - py, st[2] - pz
    torque_com = (tx + (ly * fz - lz * fy), ty + (lz * fx - lx * fz), tz + (lx * fy - ly * fx))
    # hand: impedance toward the target, plus the reaction of the grasp wrench, own weight compensated
    kp, kd, kr, kdr, inv_m, inv_i, dt = cst[18], cst[19], cst[20], cst[21], cst[22], cst[23], cst[24]
    # e_r = rotvec(R_t R_h^T)
    e = np.empty(9)
    for a in range(3):
        for b in range(3):
            e[3 * a + b] = (
                tg[i, 6 + 3 * a] * st[3 + 3 * b] + tg[i, 7 + 3 * a] * st[4 + 3 * b] + tg[i, 8 + 3 * a] * st[5 + 3 * b]
            )
    ex, ey, ez = _rotvec(e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8])
    cx, cy, cz = _matvec3(st, 3, cst[12], cst[13], cst[14])  # R_h c_g
    ffx, ffy, ffz = cst[15], cst[16], cst[17]
    mx, my, mz = cy * ffz - cz * ffy, cz * ffx - cx * ffz, cx * ffy - cy * ffx
    acc = (
        (kp * (tg[i, 0] - st[0]) + kd * (tg[i, 3] - st[12]) - fx + ffx) * inv_m,
        (kp * (tg[i, 1] - st[1]) + kd * (tg[i, 4] - st[13]) - fy + ffy) * inv_m,
        (kp * (tg[i, 2] - st[2]) + kd * (tg[i, 5] - st[14]) - fz + ffz) * inv_m,
    )
    alpha = (
        (kr * ex + kdr * (tg[i, 15] - st[15]) - tx + mx) * inv_i,
        (kr * ey + kdr * (tg[i, 16] - st[16]) - ty + my) * inv_i,
        (kr * ez + kdr * (tg[i, 17] - st[17]) - tz + mz) * inv_i,
    )
    for a in range(3):
        st[12 + a] += dt * acc[a]
        st[a] += dt * st[12 + a]
        st[15 + a] += dt * alpha[a]
    # R_h <- expmap(w_h dt) R_h
    x, y, z = st[15] * dt, st[16] * dt, st[17] * dt
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < 1e-12:
        s_, c1 = 1.0, 0.0
    else:
        s_, c1 = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    ex_ = np.empty(9)
    ex_[0], ex_[1], ex_[2] = 1.0 - c1 * (y * y + z * z), c1 * x * y - s_ * z, c1 * x * z + s_ * y
    ex_[3], ex_[4], ex_[5] = c1 * x * y + s_ * z, 1.0 - c1 * (x * x + z * z), c1 * y * z - s_ * x
    ex_[6], ex_[7], ex_[8] = c1 * x * z - s_ * y, c1 * y * z + s_ * x, 1.0 - c1 * (x * x + y * y)
    r = np.empty(9)
    for a in range(3):
        for b in range(3):
            r[3 * a + b] = ex_[3 * a] * st[3 + b] + ex_[3 * a + 1] * st[6 + b] + ex_[3 * a + 2] * st[9 + b]
    for a in range(9):
        st[3 + a] = r[a]
    return (fx, fy, fz), torque_com
