"""Per-frame SOCP that explains the tactile wrench with point forces on candidate contact points.

docs/design.md 5.7 / the paper's "Analytical Contact Force Optimization" (κ = 2: a 60° cone):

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
  norm (same minimizer; see EcosCones / CompiledSocp). The optimal value is accurate to ~1e-8; the forces,
  on an objective as flat as λ = 1e-3 makes it, to ~1e-5 of the largest force (up to ~1e-4 on random
  frames with tilted cones, tested), and points the optimum puts at the cone apex keep ~1e-6 (relative)
  of interior-point slack. ECOS returns optimal_inaccurate
  for λ ≲ 1e-8; Clarabel then takes over.
- The compiled problems (direct ECOS cone data, the cvxpy form for other solvers, the per-thread caches)
  are physics.socp_problem's; its docstring has their numerics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from physics.socp_frame import (
    first_non_finite,
    frame_arrays,
    grasp_matrix,
    gravity_wrench,
    select_candidates,
)
from physics.socp_problem import SOLVED, CompiledSocp, FreshCache, SocpConfig, shared_cache, slots_for
from physics.socp_problem import clear_shared_caches as clear_shared_caches  # re-exported: part of the API

# Accepted cone violation (‖f‖ − κ f·n) on the normalized problem (‖W‖ = 1): the solvers stop at ~1e-8
# feasibility, so anything much larger means a broken solution, not a tolerance.
_CONE_TOL = 1e-6
# A wrench no gripper of this kind carries (N, N m): a GelSight grasp holds a few N. Beyond this the
# input is broken (a sensor model 1e300 stiff), and solving it would only return scaled garbage.
MAX_WRENCH = 1e4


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


@dataclass(frozen=True, eq=False)
class SocpInputs:
    """What the forces are solved from, for one frame (points (n, 3), normals (n, 3), c (n,), hand pose (7,),
    W_tac (6,), com (3,)) or for F frames (each with a leading F axis): candidate points and inward normals in
    W, their contact probabilities, the gripper pose, the tactile wrench, and the tool's mass and centre of
    mass (gravity's share of the wrench; 0 and None leave it out). Checked where it is solved."""

    points_world: np.ndarray
    normals_world: np.ndarray
    prob: np.ndarray
    hand_pose: np.ndarray
    w_tac: np.ndarray
    mass: float = 0.0
    com_world: np.ndarray | None = None

    def frame(self, i: int, idx: np.ndarray) -> SocpInputs:
        """Frame i of a batch, its candidates idx."""
        return SocpInputs(
            self.points_world[i, idx],
            self.normals_world[i, idx],
            self.prob[i, idx],
            self.hand_pose[i],
            self.w_tac[i],
            self.mass,
            None if self.com_world is None else self.com_world[i],
        )


@dataclass(frozen=True)
class _Frame:
    """One frame checked and normalized for the solvers: n candidates (keep: the indices solved when more than
    max_points), G, the target wrench and its norm `scale`, unit normals, the regularizer's sqrt weights."""

    n: int
    keep: np.ndarray | None
    g: np.ndarray
    target: np.ndarray
    scale: float
    unit_n: np.ndarray
    sqrt_w: np.ndarray
    notes: list[str]


@dataclass
class SocpSolver:
    """Solves frames with compiled problems cached by size: `direct` holds the direct-ECOS problems by
    candidate count, `compiled` the cvxpy ones by slot bucket, `compilations` counts those builds per
    bucket. shared: take this thread's caches for an equal config (see shared_cache), so building a
    SocpSolver per block compiles nothing after the first; shared=False (or caches passed in) keeps
    this solver's own."""

    config: SocpConfig = field(default_factory=SocpConfig)
    compiled: dict[int, CompiledSocp] = field(default_factory=FreshCache)
    compilations: dict[int, int] = field(default_factory=FreshCache)
    direct: dict[int, CompiledSocp] = field(default_factory=FreshCache)
    shared: bool = True

    def __post_init__(self) -> None:
        if self.shared and all(type(d) is FreshCache for d in (self.compiled, self.compilations, self.direct)):
            cache = shared_cache(self.config)
            if cache is not None:
                self.compiled, self.compilations, self.direct = cache

    def _get(self, slots: int) -> CompiledSocp:
        """The cvxpy-path problem for a slot bucket."""
        if slots not in self.compiled:
            self.compiled[slots] = CompiledSocp(slots, direct_ecos=False)
            self.compilations[slots] = self.compilations.get(slots, 0) + 1
        return self.compiled[slots]

    def _direct(self, n: int) -> CompiledSocp:
        """The direct-ECOS problem for exactly n points."""
        if n not in self.direct:
            self.direct[n] = CompiledSocp(n, direct_ecos=True)
        return self.direct[n]

    def problem_for(self, solver: str, n: int) -> CompiledSocp:
        """Where `solver` solves a frame of n kept candidates: direct ECOS at n, else the cvxpy bucket."""
        if solver == "ECOS" and self.config.direct_ecos:
            return self._direct(n)
        return self._get(slots_for(n, self.config.max_points))

    def solve_frame(self, x: SocpInputs) -> FrameSolution:
        """One frame's forces on its candidates.

        Never raises: bad input, solver exceptions and rejected solutions become valid=False with a reason.
        More than max_points candidates: the highest-c max_points are solved, the rest get zero force.
        """
        frame = self._prepare(x)
        if isinstance(frame, FrameSolution):
            return frame
        best, last_status = self._try_solvers(frame)
        n = frame.n
        if best is None:
            return FrameSolution(
                np.zeros((n, 3)), last_status, "", float("nan"), False, "; ".join(frame.notes) or "no solver accepted"
            )
        status, name, f = best
        f = f * frame.scale
        r = frame.g @ f.reshape(-1) - frame.target
        residual = math.sqrt(float(r @ r))
        if frame.keep is None:
            forces = f
        else:
            forces = np.zeros((n, 3))
            forces[frame.keep] = f
        return FrameSolution(forces, status, name, residual, True, "; ".join(frame.notes))

    def _prepare(self, x: SocpInputs) -> _Frame | FrameSolution:
        """The checked, normalized frame, or the FrameSolution that ends it early (bad input, nothing to solve)."""
        cfg = self.config
        try:
            arrays_in = frame_arrays(x.points_world, x.normals_world, x.prob, x.hand_pose, x.w_tac, x.com_world)
        except (TypeError, ValueError) as exc:
            n_guess = int(np.size(x.prob)) if np.ndim(x.prob) == 1 else 0
            return FrameSolution(np.zeros((n_guess, 3)), "invalid_input", "", float("nan"), False, str(exc))
        pts, nrm, c, pose, w_tac, com = arrays_in
        n = len(pts)

        def invalid(status: str, reason: str) -> FrameSolution:
            return FrameSolution(np.zeros((n, 3)), status, "", float("nan"), False, reason)

        if n == 0:
            return invalid("no_candidates", "no candidate points")
        bad = first_non_finite(pts, nrm, c, pose, w_tac, x.mass, com)
        if bad:
            return invalid("invalid_input", bad)
        norms2 = np.einsum("ij,ij->i", nrm, nrm)
        quat = pose[3:]
        if norms2.min() < 1e-18 or float(quat @ quat) < 1e-18:  # ‖·‖ < 1e-9
            return invalid("invalid_input", "zero-length normal or quaternion")

        notes: list[str] = []
        keep: np.ndarray | None = None  # None: all n
        if n > cfg.max_points:
            keep = np.flatnonzero(select_candidates(c, cfg.max_points, min_prob=-np.inf))
            notes.append(f"kept {cfg.max_points} of {n} candidates")
            pts, nrm, c, norms2 = pts[keep], nrm[keep], c[keep], norms2[keep]
        g = grasp_matrix(pts, pose)
        mass = float(x.mass)
        if mass == 0.0 or com is None:
            target, grav_norm = w_tac, 0.0
        else:
            w_grav = gravity_wrench(pose, mass, com)
            target, grav_norm = w_tac - w_grav, math.sqrt(float(w_grav @ w_grav))
        # Solve for f / scale: the problem is homogeneous in (f, W), and O(1) data makes the solvers'
        # absolute tolerances relative to the frame's load, from 0.1 N to 100 N alike.
        # w @ w of a finite 1e200 N overflows to inf, and inf <= inf used to send an absurd wrench down the
        # zero-wrench shortcut as "optimal" with zero force: an overflow is refused first.
        with np.errstate(over="ignore", invalid="ignore"):
            scale = math.sqrt(float(target @ target))
            w_norm = math.sqrt(float(w_tac @ w_tac))
        if not (math.isfinite(scale) and math.isfinite(w_norm)):
            return invalid("invalid_input", "wrench overflows (|W|² is not finite)")
        if max(w_norm, scale) > MAX_WRENCH:
            return invalid(
                "implausible_wrench",
                f"|W| = {max(w_norm, scale):.3g} exceeds {MAX_WRENCH:g} (N, N m): "
                "not a tactile wrench (check the sensor model and calibration)",
            )
        if scale <= 1e-12 * (w_norm + grav_norm):
            # Nothing to explain (e.g. a tool hanging in the air): the strictly convex objective's exact
            # optimum is f = 0, which an interior-point solver would only approach to its tolerance.
            return FrameSolution(np.zeros((n, 3)), cp.OPTIMAL, "exact", 0.0, True, "zero target wrench")
        unit_n = nrm / np.sqrt(norms2)[:, None]
        sqrt_w = np.sqrt(cfg.lam / (np.maximum(c, 0.0) + cfg.eps))
        return _Frame(n, keep, g, target, scale, unit_n, sqrt_w, notes)

    def _try_solvers(self, frame: _Frame) -> tuple[tuple[str, str, np.ndarray] | None, str]:
        """(status, solver, f / scale) of the first clean solution (or the best inaccurate one), and the last status."""
        cfg = self.config
        m, unit_n, notes = len(frame.sqrt_w), frame.unit_n, frame.notes
        solvers = [cfg.solver] + ([cfg.fallback] if cfg.fallback and cfg.fallback != cfg.solver else [])
        best: tuple[str, str, np.ndarray] | None = None
        last_status = "solver_error"
        data = (frame.g, frame.target / frame.scale, frame.sqrt_w, cfg.cone_ratio * unit_n)
        for name in solvers:
            try:
                compiled = self.problem_for(name, m)
                compiled.set(*data)
            except Exception as exc:  # noqa: BLE001 - a frame must never take the run down
                notes.append(f"{name}: setup failed: {type(exc).__name__}: {exc}")
                continue
            try:
                status, f = compiled.solve(name, cfg.opts_for(name))
            except Exception as exc:  # noqa: BLE001 - SolverError, ValueError from solver interfaces, ...
                notes.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            last_status = status
            if status not in SOLVED or f is None or not np.isfinite(f).all():
                notes.append(f"{name}: status {status}")
                continue
            f = f[: 3 * m].reshape(m, 3)
            along = cfg.cone_ratio * np.einsum("ij,ij->i", f, unit_n)
            violation = float((np.sqrt(np.einsum("ij,ij->i", f, f)) - along).max())
            if violation > _CONE_TOL * max(1.0, float(np.abs(f).max())):
                notes.append(f"{name}: cone violated by {violation:.2e}")
                continue
            if status == cp.OPTIMAL:
                return (status, name, f), last_status
            if best is None:  # keep an inaccurate answer, but let the fallback try for a clean one
                best = (status, name, f)
            notes.append(f"{name}: status {status}")
        return best, last_status

    def solve_frames(self, x: SocpInputs, min_prob: float = 0.0) -> FramesSolution:
        """Every frame of a batch x (F, P, 3) points / normals, c (F, P), poses (F, 7), W_tac (F, 6), com (F, 3).

        Candidates per frame: c > min_prob, at most max_points (highest c). A frame without candidates is
        invalid ('no_candidates'): the caller decides whether that means zero force (not in contact).
        """
        x = SocpInputs(
            np.asarray(x.points_world, dtype=np.float64),
            np.asarray(x.normals_world, dtype=np.float64),
            np.asarray(x.prob, dtype=np.float64),
            x.hand_pose,
            x.w_tac,
            x.mass,
            x.com_world,
        )
        c = x.prob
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
            sol = self.solve_frame(x.frame(i, idx))
            solve_time[i] = time.perf_counter() - t0
            forces[i, idx] = sol.forces
            valid[i], residual[i] = sol.valid, sol.residual_norm
            status[i], solver[i], reason[i] = sol.status, sol.solver, sol.reason
        return FramesSolution(
            forces, cand, valid, status.astype(str), solver.astype(str), residual, reason.astype(str), solve_time
        )
