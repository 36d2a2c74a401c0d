"""Compiled CPU kernels of the two index ops that are loops by nature (learning/ops.py calls them).

Farthest point sampling is m dependent picks, and a ball query scans each centre's points in index
order; as torch ops they are hundreds of small kernels per batch, or a (B, M, N) distance matrix that
is sorted. Here each cloud is one loop nest (numba, serial: its OpenMP layer would be a second OpenMP
runtime beside torch's, and serial is already 3x faster than the torch ops on two cores). The
arithmetic is the torch path's (learning/ops.py keeps it for tensors off the CPU): squared distances as
(dx*dx + dy*dy) + dz*dz in the points' dtype, ties to the lowest index.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def farthest_point_sample(xyz: np.ndarray, m: int) -> np.ndarray:
    """(B, N, 3) -> (B, m) int64 picks, starting at index 0; ties go to the lowest index."""
    b, n = xyz.shape[0], xyz.shape[1]
    out = np.empty((b, m), dtype=np.int64)
    for c in range(b):
        x = xyz[c]
        dist = np.full(n, np.inf, dtype=xyz.dtype)
        far = 0
        for i in range(m):
            out[c, i] = far
            px, py, pz = x[far, 0], x[far, 1], x[far, 2]
            best, arg = -1.0, 0
            for j in range(n):
                dx, dy, dz = x[j, 0] - px, x[j, 1] - py, x[j, 2] - pz
                d = dx * dx + dy * dy + dz * dz
                if d < dist[j]:
                    dist[j] = d
                if dist[j] > best:
                    best, arg = dist[j], j
            far = arg
    return out


@njit(cache=True)
def ball_query(r2: float, nsample: int, xyz: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(B, M, nsample) int64: per centre the first-by-index points with d^2 <= r2 (the squared radius,
    in the points' dtype), padded with the first; an empty ball falls back to the nearest point (the
    first of equals)."""
    b, n, mc = xyz.shape[0], xyz.shape[1], centres.shape[1]
    out = np.empty((b, mc, nsample), dtype=np.int64)
    for c in range(b):
        x = xyz[c]
        for i in range(mc):
            px, py, pz = centres[c, i, 0], centres[c, i, 1], centres[c, i, 2]
            k, near, near_d = 0, 0, np.inf
            for j in range(n):
                dx, dy, dz = x[j, 0] - px, x[j, 1] - py, x[j, 2] - pz
                d = dx * dx + dy * dy + dz * dz
                if d <= r2:
                    out[c, i, k] = j
                    k += 1
                    if k == nsample:
                        break
                elif k == 0 and d < near_d:
                    near, near_d = j, d
            if k == 0:
                out[c, i, 0] = near
                k = 1
            for q in range(k, nsample):
                out[c, i, q] = out[c, i, 0]
    return out
