"""label_real: ms per frame of physics.pseudo_labels.solve_block against the bare ECOS solves of the same cones.

Input: one block of 256 frames (label_real.frames_per_block) of a synthetic but realistic scrape with the
default scraper: the tool leans 0.75 +- 0.15 rad (rocking) and approaches (40 frames), slides its edge 6 cm over a
table 0.1-0.5 mm deep (176 frames, in contact), and lifts (40 frames). World points and inward normals are the
tool's surface points / normals at those poses; probabilities are the real-frame heuristic
(physics.pseudo_labels.candidate_mask + the sim label's form on the height above the table, only in
contact frames); the wrench is G f for known forces on the lowest edge points (normal 1.5-2.5 N shared
among them, friction 0.4 against the motion) through physics.socp.grasp_matrix, plus 2 % noise.

Ours: solve_block(block, SocpConfig(...label_real defaults)), the stage's per-block function as the dask
task runs it (SocpSolver shares its compiled problems per thread, so repeated blocks compile nothing).
Raw: the exact ECOS cone data of each solved frame, captured in an untimed pass from the problem the
solver solves, passed to ecos.solve(c, G, h, dims, A, b) directly with the same options.
Both are per solved (in-contact) frame. The JSON also reports a warm SocpSolver (compilations reused).
"""

from __future__ import annotations

from typing import Any
from unittest import mock

import numpy as np

from bench._common import compare, measure, row, tool

TARGET = 1.3  # ours / raw ms per frame
FRAMES_APPROACH, FRAMES_CONTACT, FRAMES_LIFT = 40, 176, 40
TABLE_Z = 0.02
TILT, HEADING, ROCK = 0.75, 0.3, 0.15  # rad: the lean sweeps EpisodeRanges.tilt_scrape
STROKE = 0.06  # m
DEPTH = 0.0003  # m below the table at the edge while scraping
MU = 0.4


def scrape_block(seed: int = 7):
    """(Block, known forces per frame) of a synthetic scrape; see the module docstring."""
    from physics.labels import contact_probability, quat_to_matrix
    from physics.pseudo_labels import Block, HeuristicParams, candidate_mask
    from physics.socp import grasp_matrix
    from physics.tasks import matrix_to_quat, rot_x, rot_z

    rng = np.random.default_rng(seed)
    t = tool("scraper")
    hp = HeuristicParams()
    n = FRAMES_APPROACH + FRAMES_CONTACT + FRAMES_LIFT
    f = np.arange(n)
    # a hand-held scrape rocks: the lean wobbles by +-ROCK and the depth by +-0.2 mm, so the candidate
    # count (and the slot bucket) changes from frame to frame
    tilt = TILT + ROCK * np.sin(2 * np.pi * f / 90.0)
    rot = np.stack([rot_z(HEADING) @ rot_x(a) for a in tilt])  # (F, 3, 3)
    local = np.einsum("fij,pj->fpi", rot, t.points)  # rotated, not yet translated
    lowest = local[..., 2].min(axis=1)
    direction = rot_z(HEADING) @ np.array([0.0, 1.0, 0.0])
    depth = DEPTH + 0.0002 * np.sin(2 * np.pi * f / 37.0)
    height = (
        np.concatenate(
            [np.linspace(0.015, 0.0, FRAMES_APPROACH), np.zeros(FRAMES_CONTACT), np.linspace(0.0, 0.02, FRAMES_LIFT)]
        )
        - depth
    )
    along = np.concatenate(
        [np.zeros(FRAMES_APPROACH), np.linspace(0.0, STROKE, FRAMES_CONTACT), np.full(FRAMES_LIFT, STROKE)]
    )
    origin = along[:, None] * direction + np.array([0.01, -0.02, 0.0])
    origin[:, 2] = TABLE_Z + height - lowest
    points = local + origin[:, None, :]  # (F, P, 3)
    normals = -np.einsum("fij,pj->fpi", rot, t.normals)  # inward
    g = np.asarray(t.grasp_pose)
    hand_pos = origin + rot @ g[:3]
    hand_quat = matrix_to_quat(rot @ quat_to_matrix(g[3:]))
    hand_pose = np.concatenate([hand_pos, hand_quat], axis=1)

    in_contact = np.zeros(n, dtype=bool)
    in_contact[FRAMES_APPROACH : FRAMES_APPROACH + FRAMES_CONTACT] = True
    gap = points[..., 2] - TABLE_Z
    keep = candidate_mask(points, TABLE_Z, hp.eps) & in_contact[:, None]
    prob = np.where(keep, contact_probability(gap, k=hp.k, half_gap=hp.half_gap), 0.0)

    wrench = np.zeros((n, 6))
    for f in np.flatnonzero(in_contact):
        touching = np.argsort(gap[f])[: max(1, min(6, int((gap[f] <= 0.0).sum())))]
        fn = 2.0 + 0.5 * np.sin(2 * np.pi * f / 60.0)
        force = (fn / len(touching)) * (np.array([0.0, 0.0, 1.0]) - MU * direction)
        w = grasp_matrix(points[f, touching], hand_pose[f]) @ np.tile(force, len(touching))
        wrench[f] = w + 0.02 * np.linalg.norm(w) * rng.standard_normal(6) / np.sqrt(6)
    return Block(points, normals, prob, hand_pose, wrench, in_contact)


def _csc(m):
    """cvxpy's csc_array -> the csc_matrix ecos.solve takes, as cvxpy's ECOS interface converts it (None stays)."""
    import scipy.sparse as sp

    return None if m is None else sp.csc_matrix((m.data, m.indices, m.indptr), shape=m.shape)


def capture_ecos_data(block, config) -> list[dict[str, Any]]:
    """The ECOS cone data (c, G, h, dims, A, b) cvxpy builds for each ECOS solve of solve_block, in order."""
    import cvxpy as cp
    from cvxpy.reductions.solvers.conic_solvers.conic_solver import ConicSolver
    from cvxpy.reductions.solvers.conic_solvers.ecos_conif import dims_to_solver_dict

    from physics.pseudo_labels import solve_block
    from physics.socp import CompiledSocp

    captured: list[dict[str, Any]] = []
    original = CompiledSocp.solve

    def capturing(self, solver, opts):
        if solver == "ECOS":
            data, _, _ = self.problem(solver).get_problem_data(cp.ECOS)
            captured.append(
                {
                    "c": data["c"],
                    "G": _csc(data["G"]),
                    "h": data["h"],
                    "dims": dims_to_solver_dict(data[ConicSolver.DIMS]),
                    "A": _csc(data["A"]),
                    "b": data["b"],
                    "opts": dict(opts),
                    "slots": self.slots,
                }
            )
        return original(self, solver, opts)

    with mock.patch.object(CompiledSocp, "solve", capturing):
        solve_block(block, config)
    return captured


def breakdown(block, config) -> dict[str, float]:
    """Median ms per solved frame of the parts of a WARM SocpSolver.solve_frame (compilations reused):
    CompiledSocp.set (Parameter values), and CompiledSocp.solve = cvxpy's Problem.solve, of which
    get_problem_data (applying the parameters to the compiled cone map) and ECOS itself are timed alone."""
    import time

    import cvxpy as cp
    import ecos
    from cvxpy.reductions.solvers.conic_solvers.conic_solver import ConicSolver
    from cvxpy.reductions.solvers.conic_solvers.ecos_conif import dims_to_solver_dict

    from physics.socp import CompiledSocp, SocpInputs, SocpSolver

    idx = np.flatnonzero(block.solve)
    sub = (block.points[idx], block.normals[idx], block.prob[idx], block.hand_pose[idx], block.wrench[idx])
    solver = SocpSolver(config)
    solver.solve_frames(SocpInputs(*sub))  # compile every bucket first
    rec: dict[str, list[float]] = {"set": [], "problem_solve": [], "get_problem_data": [], "ecos": [], "diag": []}
    orig_set, orig_solve = CompiledSocp.set, CompiledSocp.solve

    def timed_set(self, *args):
        t0 = time.perf_counter()
        orig_set(self, *args)
        rec["set"].append(time.perf_counter() - t0)

    def timed_solve(self, name, opts):
        if name == "ECOS":
            t0 = time.perf_counter()
            data, _, _ = self.problem(name).get_problem_data(cp.ECOS)
            t1 = time.perf_counter()
            g, a, dims = _csc(data["G"]), _csc(data["A"]), dims_to_solver_dict(data[ConicSolver.DIMS])
            t2 = time.perf_counter()
            ecos.solve(data["c"], g, data["h"], dims, a, data["b"], verbose=False, **opts)
            t3 = time.perf_counter()
            rec["get_problem_data"].append(t1 - t0)
            rec["ecos"].append(t3 - t2)
            rec["diag"].append(t3 - t0)  # this diagnostic's own time, subtracted from the frame's total below
        t4 = time.perf_counter()
        out = orig_solve(self, name, opts)
        rec["problem_solve"].append(time.perf_counter() - t4)
        return out

    with mock.patch.object(CompiledSocp, "set", timed_set), mock.patch.object(CompiledSocp, "solve", timed_solve):
        sol = solver.solve_frames(SocpInputs(*sub))
    if not np.all(sol.solver == "ECOS") or len(rec["ecos"]) != len(idx):
        raise AssertionError(f"bench label_real breakdown: not every frame was an ECOS solve: {set(sol.reason)}")
    a = {k: np.asarray(v) for k, v in rec.items()}
    total = sol.solve_time - a["diag"]
    med = lambda x: 1e3 * float(np.median(x))  # noqa: E731
    return {
        "solve_frame_total": med(total),
        "ecos": med(a["ecos"]),
        "cvxpy_problem_solve": med(a["problem_solve"]),
        "cvxpy_get_problem_data": med(a["get_problem_data"]),  # parameters -> cone data (inside problem_solve)
        "cvxpy_around_ecos": med(a["problem_solve"] - a["ecos"]),  # cone data, conversion, unpacking
        "compiled_set": med(a["set"]),
        "socp_python_outside_cvxpy": med(total - a["problem_solve"] - a["set"]),  # checks, G, scaling, cone check
    }


def run() -> dict[str, Any]:
    import ecos

    from physics.pseudo_labels import solve_block
    from physics.socp import SocpInputs, SocpSolver
    from physics.socp_problem import SocpConfig
    from schemas.params.real import LabelRealParams
    from schemas.real import STATUS_NAMES

    p = LabelRealParams()
    config = SocpConfig(lam=p.lam, eps=p.socp_eps, cone_ratio=p.cone_ratio, max_points=p.max_points)
    block = scrape_block()
    solved = int(block.solve.sum())
    cand = (block.prob > 0).sum(axis=1)[block.solve]

    _, status, residual, reasons = solve_block(block, config)
    problems = capture_ecos_data(block, config)

    def raw() -> list:
        return [
            ecos.solve(d["c"], d["G"], d["h"], d["dims"], d["A"], d["b"], verbose=False, **d["opts"]) for d in problems
        ]

    sols = raw()
    exit_flags = [s["info"]["exitFlag"] for s in sols]
    iters = [s["info"]["iter"] for s in sols]
    ecos_internal_ms = 1e3 * float(np.median([s["info"]["timing"]["runtime"] for s in sols]))

    t_ours, t_raw = compare(lambda: solve_block(block, config), raw, repeats=5, min_time=0.0)
    idx = np.flatnonzero(block.solve)
    sub = (block.points[idx], block.normals[idx], block.prob[idx], block.hand_pose[idx], block.wrench[idx])
    warm = SocpSolver(config)
    t_warm = measure(lambda: warm.solve_frames(SocpInputs(*sub)), repeats=3, min_time=0.0)
    first = tuple(a[:1] for a in sub)
    t_fresh_first = measure(lambda: SocpSolver(config).solve_frames(SocpInputs(*first)), repeats=3, min_time=0.0)

    ours_ms = 1e3 * t_ours.wall / solved
    raw_ms = 1e3 * t_raw.wall / max(len(problems), 1)
    names, counts = np.unique(np.array([STATUS_NAMES[s] for s in status[block.solve]]), return_counts=True)
    buckets, bcount = np.unique([d["slots"] for d in problems], return_counts=True)
    return {
        "rows": [row("label_real", "ms/frame", ours_ms, raw_ms, higher_is_better=False, target=TARGET)],
        "block": {
            "frames": int(len(block.prob)),
            "solved_frames": solved,
            "ecos_solves": len(problems),
            "candidates_per_frame": {"min": int(cand.min()), "median": float(np.median(cand)), "max": int(cand.max())},
            "slot_buckets": {int(b): int(c) for b, c in zip(buckets, bcount, strict=True)},
            "status": {str(k): int(v) for k, v in zip(names, counts, strict=True)},
            "fallbacks": int(sum("ECOS" in r for r in reasons)),
            "median_wrench_residual": float(np.median(residual[block.solve])),
        },
        "ecos": {
            "exit_flags": {str(k): int(v) for k, v in zip(*np.unique(exit_flags, return_counts=True), strict=True)},
            "median_iterations": float(np.median(iters)),
            "median_internal_runtime_ms": ecos_internal_ms,
        },
        "ms_per_frame": {
            "solve_block": ours_ms,
            "raw_ecos": raw_ms,
            "warm_socp_solver": 1e3 * t_warm.wall / solved,
            "compile_and_solve_one_frame_ms": 1e3 * t_fresh_first.wall,
        },
        "warm_breakdown_ms_per_frame": breakdown(block, config),
        "ratio_warm_solver_vs_raw": (t_warm.wall / solved) / (t_raw.wall / max(len(problems), 1)),
        "config": {
            "lam": config.lam,
            "eps": config.eps,
            "cone_ratio": config.cone_ratio,
            "max_points": config.max_points,
            "solver": config.solver,
            "fallback": config.fallback,
        },
        "timing": {
            "solve_block": t_ours.as_dict(),
            "raw_ecos_all_frames": t_raw.as_dict(),
            "warm_solver_all_frames": t_warm.as_dict(),
        },
        "note": "ratio = ours / raw milliseconds per solved frame (lower is better); ours includes cvxpy's "
        "per-block compilation (one per slot bucket) and per-frame parameter canonicalization",
    }
