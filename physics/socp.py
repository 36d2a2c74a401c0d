"""Per-frame SOCP that explains the tactile wrench with point forces on candidate contact points.

DESIGN 5.7 / the seed's "Analytical Contact Force Optimization" (κ = 2: a 60° cone):

    min_f ‖G f − W‖² + λ Σ_i ‖f_i‖² / (c_i + ε)   s.t.  ‖f_i‖ ≤ κ (f_i · n_i)

Conventions (SI; physics.pads / physics.scene):
- f_i is the force the environment applies to the tool at p_i, in the WORLD frame (like the sim force
  labels of physics.labels); p_i are world points; n_i the inward unit normal (into the tool: the
  direction a pushing contact force acts).
- W_tac is the grasp wrench: the wrench the tool exerts on the gripper, in G, about G's origin
  (hand_pose = pose of G in W, xyz + quaternion xyzw).
- Quasi-static equilibrium of the tool: Σ f_i + m g + (pads on tool) = 0 and the gripper feels the
  opposite of the pads' wrench, so W_tac = Σ_i G_i f_i + W_grav with
      G_i = [R^T ; [r_i]x R^T],  r_i = R^T (p_i − p_G),   W_grav = [R^T m g ; c × R^T m g],
  c = R^T (com − p_G); the same weight wrench physics.scene uses for the initial sag. The SOCP fits
  W = W_tac − W_grav, so a tool hanging in the air (W_tac = W_grav) gets zero contact force.

Numerics:
- Each frame is solved for f/‖W‖ (the problem is homogeneous in (f, W)), so the solvers' absolute
  tolerances act relative to the frame's load. The objective is one sum of squares, minimized as its
  norm (same minimizer; see CompiledSocp). The optimal value is accurate to ~1e-8; the forces, on an
  objective as flat as λ = 1e-3 makes it, to ~1e-5 of the largest force, and points the optimum puts
  at the cone apex keep ~1e-6 (relative) of interior-point slack. ECOS returns optimal_inaccurate
  for λ ≲ 1e-8; Clarabel then takes over.
- One cvxpy problem per slot count, with G, W, the weights sqrt(λ/(c+ε)) and the scaled normals κ n as
  Parameters (DPP: cvxpy compiles the parameter → cone-data map on the first solve and reuses it).
  Slot counts are powers of two up to max_points; a frame with fewer candidates is padded with dummy
  points that have zero G columns and a unit weight: the problem separates, so their optimal force is
  0 and the real points' problem is unchanged (tested). Buckets bound the compilations to
  log2(max_points) − 1 while wasting at most 2x in size; exact-size caching would compile up to
  max_points problems, padding everything to max_points would solve 64-point problems for 3-point frames.
- cvxpy keys its compiled cache on the solver name (Cache.make_key(solver, gp, ignore_dpp,
  use_quad_obj), cvxpy 1.9 problems/problem.py), so each solver gets its own cp.Problem over the
  shared expressions: falling back to Clarabel never throws away ECOS's compiled map.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from physics.labels import quat_to_matrix
from physics.pads import skew

GRAVITY = 9.81
_MIN_SLOTS = 4
# Accepted cone violation (‖f‖ − κ f·n) on the normalized problem (‖W‖ = 1): the solvers stop at ~1e-8
# feasibility, so anything much larger means a broken solution, not a tolerance.
_CONE_TOL = 1e-6


@dataclass(frozen=True)
class SocpConfig:
    """lam, eps: regularizer λ Σ ‖f_i‖²/(c_i + ε); cone_ratio κ: ‖f‖ ≤ κ f·n (half-angle acos(1/κ));
    max_points: candidates kept per frame (highest c); solver / fallback: cvxpy solver names, tried in
    order (fallback None: no second try); solver_opts: per-solver keyword options for cvxpy's solve."""

    lam: float = 1e-3
    eps: float = 1e-3
    cone_ratio: float = 2.0
    max_points: int = 64
    solver: str = "ECOS"
    fallback: str | None = "CLARABEL"
    solver_opts: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()

    def opts_for(self, solver: str) -> dict[str, float]:
        return dict(dict(self.solver_opts).get(solver, ()))


@dataclass(frozen=True)
class FrameSolution:
    """forces (n, 3) world, on the tool (zeros for an invalid frame); status: the accepted solver's cvxpy
    status, or why nothing was accepted; solver: who solved it ('' if none, 'exact' when W_tac − W_grav
    is zero and f = 0 needs no solver); residual_norm:
    ‖G f + W_grav − W_tac‖ (NaN if invalid); reason: '' when clean, else what went wrong / fell back."""

    forces: np.ndarray
    status: str
    solver: str
    residual_norm: float
    valid: bool
    reason: str


@dataclass(frozen=True)
class FramesSolution:
    """solve_frames output: forces (F, P, 3) dense over all points (zero off the kept candidates),
    candidates (F, P) bool, and per-frame valid / status / solver / residual_norm / reason / solve_time."""

    forces: np.ndarray
    candidates: np.ndarray
    valid: np.ndarray
    status: np.ndarray
    solver: np.ndarray
    residual_norm: np.ndarray
    reason: np.ndarray
    solve_time: np.ndarray


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def grasp_matrix(points_world: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """G (6, 3n): world-frame point forces at world points (n, 3) → wrench on the gripper in G about its origin."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    pose = np.asarray(hand_pose, dtype=np.float64)
    rot_t = quat_to_matrix(pose[3:7]).T  # world → G
    r = (pts - pose[:3]) @ rot_t.T  # (n, 3) in G
    top = np.broadcast_to(rot_t, (len(pts), 3, 3))
    bottom = skew(r) @ rot_t  # [r]x R^T, (n, 3, 3)
    blocks = np.concatenate([top, bottom], axis=1)  # (n, 6, 3)
    return blocks.transpose(1, 0, 2).reshape(6, 3 * len(pts))


def gravity_wrench(
    hand_pose: np.ndarray, mass: float, com_world: np.ndarray | None, gravity: float = GRAVITY
) -> np.ndarray:
    """The tool weight's wrench on the gripper (6,), in G about G's origin; zero when mass is 0 or com unknown."""
    if mass == 0.0 or com_world is None:
        return np.zeros(6)
    weight = np.array([0.0, 0.0, -mass * gravity])
    return grasp_matrix(np.asarray(com_world, dtype=np.float64)[None], hand_pose) @ weight


def select_candidates(prob: np.ndarray, max_points: int, min_prob: float = 0.0) -> np.ndarray:
    """Mask (..., P) of at most max_points points per row with c > min_prob, the highest c first; ties go
    to the lower index (stable sort), so the choice is deterministic."""
    prob = np.asarray(prob, dtype=np.float64)
    order = np.argsort(-prob, axis=-1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.broadcast_to(np.arange(prob.shape[-1]), prob.shape), axis=-1)
    return (prob > min_prob) & (rank < max_points)


# ---------------------------------------------------------------------------------------------
# Compiled problem
# ---------------------------------------------------------------------------------------------


class CompiledSocp:
    """The SOCP for a fixed number of slots, Parameters for all frame data, one cp.Problem per solver."""

    def __init__(self, slots: int) -> None:
        self.slots = slots
        self.g = cp.Parameter((6, 3 * slots), name="G")
        self.w = cp.Parameter(6, name="W")
        self.sqrt_weight = cp.Parameter(3 * slots, nonneg=True, name="sqrt_weight")
        self.normals = cp.Parameter((slots, 3), name="kappa_n")  # κ n_i, so κ is data, not structure
        self.f = cp.Variable(3 * slots, name="f")
        forces = cp.reshape(self.f, (slots, 3), order="C")
        # The objective is one sum of squares ‖[G f − W; sqrt(w) ∘ f]‖², so its norm has the same minimizer.
        # As a plain SOC epigraph the solvers' absolute gap tolerance (1e-8) then bounds the norm, not the
        # square: with the square, a frame whose optimum is ~1e-9 (small λ, an explainable wrench) stops
        # before the regularizer has any say in where the force goes.
        self._objective = cp.Minimize(
            cp.norm(cp.hstack([self.g @ self.f - self.w, cp.multiply(self.sqrt_weight, self.f)]), 2)
        )
        self._constraints = [cp.SOC(cp.sum(cp.multiply(self.normals, forces), axis=1), forces, axis=1)]
        self.problems: dict[str, cp.Problem] = {}

    def problem(self, solver: str) -> cp.Problem:
        if solver not in self.problems:
            prob = cp.Problem(self._objective, self._constraints)
            if not prob.is_dcp(dpp=True):  # guards the compile-once promise
                raise AssertionError("SOCP is not DPP")
            self.problems[solver] = prob
        return self.problems[solver]

    def set(self, g: np.ndarray, w: np.ndarray, sqrt_weight: np.ndarray, normals: np.ndarray) -> None:
        """Fill the parameters for n ≤ slots points; pad with decoupled dummies (zero G, unit weight)."""
        n = normals.shape[0]
        gp = np.zeros((6, 3 * self.slots))
        gp[:, : 3 * n] = g
        sw = np.ones(3 * self.slots)
        sw[: 3 * n] = np.repeat(sqrt_weight, 3)
        nn = np.zeros((self.slots, 3))
        nn[:, 2] = 1.0  # any unit normal: f = 0 is the dummy's optimum whatever its cone
        nn[:n] = normals
        self.g.value, self.w.value, self.sqrt_weight.value, self.normals.value = gp, w, sw, nn

    def solve(self, solver: str, opts: dict[str, float]) -> tuple[str, np.ndarray | None]:
        prob = self.problem(solver)
        with warnings.catch_warnings():  # inaccurate results are reported through the status instead
            warnings.simplefilter("ignore")
            prob.solve(solver=solver, **opts)
        # A copy: the variable is shared by the per-solver problems, and the fallback overwrites its value.
        return prob.status, (None if self.f.value is None else np.array(self.f.value, dtype=np.float64))


_FrameArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


def _frame_arrays(
    points: np.ndarray,
    normals: np.ndarray,
    prob: np.ndarray,
    hand_pose: np.ndarray,
    w_tac: np.ndarray,
    com: np.ndarray | None,
) -> _FrameArrays:
    """Float arrays of one frame's inputs, or ValueError naming the one with the wrong shape."""
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    c = np.asarray(prob, dtype=np.float64)
    pose = np.asarray(hand_pose, dtype=np.float64)
    w = np.asarray(w_tac, dtype=np.float64)
    com = None if com is None else np.asarray(com, dtype=np.float64)
    n = len(c) if c.ndim == 1 else -1
    for name, arr, shape in (("prob", c, (n,)), ("points", pts, (n, 3)), ("normals", nrm, (n, 3)),
                             ("hand_pose", pose, (7,)), ("w_tac", w, (6,)), ("com", com, (3,))):  # fmt: skip
        if arr is not None and arr.shape != shape:
            raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    return pts, nrm, c, pose, w, com


def slots_for(n: int, max_points: int) -> int:
    """Power-of-two bucket ≥ n (at least _MIN_SLOTS), capped at max_points."""
    return int(min(max(_MIN_SLOTS, 1 << max(int(n) - 1, 0).bit_length()), max_points))


_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


@dataclass
class SocpSolver:
    """Solves frames with compiled problems cached by slot count; `compilations` counts builds per size."""

    config: SocpConfig = field(default_factory=SocpConfig)
    compiled: dict[int, CompiledSocp] = field(default_factory=dict)
    compilations: dict[int, int] = field(default_factory=dict)

    def _get(self, slots: int) -> CompiledSocp:
        if slots not in self.compiled:
            self.compiled[slots] = CompiledSocp(slots)
            self.compilations[slots] = self.compilations.get(slots, 0) + 1
        return self.compiled[slots]

    def solve_frame(
        self,
        points_world: np.ndarray,
        normals_world: np.ndarray,
        prob: np.ndarray,
        hand_pose: np.ndarray,
        w_tac: np.ndarray,
        mass: float = 0.0,
        com_world: np.ndarray | None = None,
    ) -> FrameSolution:
        """One frame: candidates (n, 3) points / inward normals in W, c (n,), hand pose (7,), W_tac (6,).

        Never raises: bad input, solver exceptions and rejected solutions become valid=False with a reason.
        More than max_points candidates: the highest-c max_points are solved, the rest get zero force.
        """
        cfg = self.config
        try:
            arrays_in = _frame_arrays(points_world, normals_world, prob, hand_pose, w_tac, com_world)
        except (TypeError, ValueError) as exc:
            n_guess = int(np.size(prob)) if np.ndim(prob) == 1 else 0
            return FrameSolution(np.zeros((n_guess, 3)), "invalid_input", "", float("nan"), False, str(exc))
        pts, nrm, c, pose, w_tac, com = arrays_in
        n = len(pts)
        zeros = np.zeros((n, 3))

        def invalid(status: str, reason: str) -> FrameSolution:
            return FrameSolution(zeros, status, "", float("nan"), False, reason)

        if n == 0:
            return invalid("no_candidates", "no candidate points")
        arrays = {"points": pts, "normals": nrm, "prob": c, "hand_pose": pose, "w_tac": w_tac, "mass": mass}
        if com is not None:
            arrays["com"] = com
        for name, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                return invalid("invalid_input", f"non-finite values in {name}")
        norms = np.linalg.norm(nrm, axis=1)
        if np.any(norms < 1e-9) or np.linalg.norm(pose[3:]) < 1e-9:
            return invalid("invalid_input", "zero-length normal or quaternion")

        notes: list[str] = []
        keep = np.arange(n)
        if n > cfg.max_points:
            keep = np.flatnonzero(select_candidates(c, cfg.max_points, min_prob=-np.inf))
            notes.append(f"kept {cfg.max_points} of {n} candidates")
        g = grasp_matrix(pts[keep], pose)
        w_grav = gravity_wrench(pose, float(mass), com)
        target = w_tac - w_grav
        # Solve for f / scale: the problem is homogeneous in (f, W), and O(1) data makes the solvers'
        # absolute tolerances relative to the frame's load, from 0.1 N to 100 N alike.
        scale = float(np.linalg.norm(target))
        if scale <= 1e-12 * (np.linalg.norm(w_tac) + np.linalg.norm(w_grav)):
            # Nothing to explain (e.g. a tool hanging in the air): the strictly convex objective's exact
            # optimum is f = 0, which an interior-point solver would only approach to its tolerance.
            return FrameSolution(zeros, cp.OPTIMAL, "exact", 0.0, True, "zero target wrench")
        unit_n = nrm[keep] / norms[keep, None]
        sqrt_w = np.sqrt(cfg.lam / (np.clip(c[keep], 0.0, None) + cfg.eps))

        solvers = [cfg.solver] + ([cfg.fallback] if cfg.fallback and cfg.fallback != cfg.solver else [])
        best: tuple[str, str, np.ndarray] | None = None
        last_status = "solver_error"
        try:
            compiled = self._get(slots_for(len(keep), cfg.max_points))
            compiled.set(g, target / scale, sqrt_w, cfg.cone_ratio * unit_n)
        except Exception as exc:  # noqa: BLE001 - a frame must never take the run down
            return invalid("solver_error", f"setup failed: {type(exc).__name__}: {exc}")
        for name in solvers:
            try:
                status, f = compiled.solve(name, cfg.opts_for(name))
            except Exception as exc:  # noqa: BLE001 - SolverError, ValueError from solver interfaces, ...
                notes.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            last_status = status
            if status not in _OK or f is None or not np.all(np.isfinite(f)):
                notes.append(f"{name}: status {status}")
                continue
            f = f[: 3 * len(keep)].reshape(-1, 3)
            along = cfg.cone_ratio * np.einsum("ij,ij->i", f, unit_n)
            violation = float(np.max(np.linalg.norm(f, axis=1) - along))
            if violation > _CONE_TOL * max(1.0, float(np.abs(f).max())):
                notes.append(f"{name}: cone violated by {violation:.2e}")
                continue
            if status == cp.OPTIMAL:
                best = (status, name, f)
                break
            if best is None:  # keep an inaccurate answer, but let the fallback try for a clean one
                best = (status, name, f)
            notes.append(f"{name}: status {status}")
        if best is None:
            return invalid(last_status, "; ".join(notes) or "no solver accepted")
        status, name, f = best
        forces = zeros.copy()
        forces[keep] = f * scale
        residual = float(np.linalg.norm(g @ forces[keep].reshape(-1) - target))
        return FrameSolution(forces, status, name, residual, True, "; ".join(notes))

    def solve_frames(
        self,
        points_world: np.ndarray,
        normals_world: np.ndarray,
        prob: np.ndarray,
        hand_pose: np.ndarray,
        w_tac: np.ndarray,
        mass: float = 0.0,
        com_world: np.ndarray | None = None,
        min_prob: float = 0.0,
    ) -> FramesSolution:
        """Frames (F, P, 3) points / normals in W, c (F, P), hand poses (F, 7), W_tac (F, 6), com (F, 3).

        Candidates per frame: c > min_prob, at most max_points (highest c). A frame without candidates is
        invalid ('no_candidates'): the caller decides whether that means zero force (not in contact).
        """
        pts = np.asarray(points_world, dtype=np.float64)
        nrm = np.asarray(normals_world, dtype=np.float64)
        c = np.asarray(prob, dtype=np.float64)
        n_frames, n_points = c.shape
        cand = select_candidates(np.nan_to_num(c, nan=-np.inf), self.config.max_points, min_prob)
        forces = np.zeros((n_frames, n_points, 3))
        valid = np.zeros(n_frames, dtype=bool)
        residual = np.full(n_frames, np.nan)
        solve_time = np.zeros(n_frames)
        status = np.empty(n_frames, dtype=object)
        solver = np.empty(n_frames, dtype=object)
        reason = np.empty(n_frames, dtype=object)
        for i in range(n_frames):  # one solver call per frame is inherent
            idx = np.flatnonzero(cand[i])
            t0 = time.perf_counter()
            sol = self.solve_frame(
                pts[i, idx], nrm[i, idx], c[i, idx], hand_pose[i], w_tac[i], mass,
                None if com_world is None else com_world[i],
            )  # fmt: skip
            solve_time[i] = time.perf_counter() - t0
            forces[i, idx] = sol.forces
            valid[i], residual[i] = sol.valid, sol.residual_norm
            status[i], solver[i], reason[i] = sol.status, sol.solver, sol.reason
        return FramesSolution(
            forces, cand, valid, status.astype(str), solver.astype(str), residual, reason.astype(str), solve_time
        )


def solve_frame(
    points_world: np.ndarray,
    normals_world: np.ndarray,
    prob: np.ndarray,
    hand_pose: np.ndarray,
    w_tac: np.ndarray,
    mass: float = 0.0,
    com_world: np.ndarray | None = None,
    config: SocpConfig | None = None,
) -> FrameSolution:
    """One-off convenience; for many frames keep a SocpSolver (or call solve_frames) to reuse compilations."""
    solver = SocpSolver(config or SocpConfig())
    return solver.solve_frame(points_world, normals_world, prob, hand_pose, w_tac, mass, com_world)


def solve_frames(
    points_world: np.ndarray,
    normals_world: np.ndarray,
    prob: np.ndarray,
    hand_pose: np.ndarray,
    w_tac: np.ndarray,
    mass: float = 0.0,
    com_world: np.ndarray | None = None,
    config: SocpConfig | None = None,
    min_prob: float = 0.0,
) -> FramesSolution:
    """All frames with one SocpSolver, so each slot count compiles once."""
    solver = SocpSolver(config or SocpConfig())
    return solver.solve_frames(points_world, normals_world, prob, hand_pose, w_tac, mass, com_world, min_prob)
