"""The compiled SOCP of physics.socp (its formulation and conventions are there), and the caches that share it.

- ECOS (the default) is called directly (ecos.solve) on cone data built here: variables x = (t, f),
  min t s.t. ‖[G f − W; sqrt(w) ∘ f]‖ ≤ t (one SOC of size 7 + 3n) and ‖f_i‖ ≤ κ n_i·f_i (n SOCs of
  size 4). The sparsity pattern depends only on n, so EcosCones builds its index arrays once per
  candidate count and a frame only refills the values (no padding: exact sizes are cheap). This is the
  cone data cvxpy builds for the same problem (tested), without cvxpy's per-frame canonicalization,
  which cost about as much as ECOS itself. Exit flags map to cvxpy's statuses (ECOS_STATUS); a solver
  error raises cvxpy's SolverError, as cvxpy would, so the fallback and the reasons read the same.
- Other solvers (the Clarabel fallback, a config naming another solver, or direct_ecos=False) go
  through cvxpy: one cvxpy problem per slot count, with G, W, the weights sqrt(λ/(c+ε)) and the scaled
  normals κ n as Parameters (DPP: cvxpy compiles the parameter → cone-data map on the first solve and
  reuses it). Slot counts are powers of two up to max_points; a frame with fewer candidates is padded
  with dummy points that have zero G columns and a unit weight: the problem separates, so their
  optimal force is 0 and the real points' problem is unchanged (tested). Buckets bound the
  compilations to log2(max_points) − 1 while wasting at most 2x in size.
- cvxpy keys its compiled cache on the solver name (Cache.make_key(solver, gp, ignore_dpp,
  use_quad_obj), cvxpy 1.9 problems/problem.py), so each solver gets its own cp.Problem over the
  shared expressions: falling back to Clarabel never throws away another solver's compiled map.
- SocpSolver(config) shares its compiled problems with every other SocpSolver of an equal config in
  the same thread (a module-level, per-thread cache), so a stage that builds one per block compiles
  nothing after its first block. Per thread, because a compiled problem holds the frame being solved.
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass

import cvxpy as cp
import ecos
import numpy as np
from scipy import sparse


@dataclass(frozen=True)
class SocpConfig:
    """lam, eps: regularizer λ Σ ‖f_i‖²/(c_i + ε); cone_ratio κ: ‖f‖ ≤ κ f·n (half-angle acos(1/κ));
    max_points: candidates kept per frame (highest c); solver / fallback: cvxpy solver names, tried in
    order (fallback None: no second try); solver_opts: per-solver keyword options for cvxpy's solve (for
    ECOS: ecos.solve's); direct_ecos: solve "ECOS" on cone data built here (EcosCones) instead of through
    cvxpy (False: cvxpy, padded to the slot buckets, like every other solver)."""

    lam: float = 1e-3
    eps: float = 1e-3
    cone_ratio: float = 2.0
    max_points: int = 64
    solver: str = "ECOS"
    fallback: str | None = "CLARABEL"
    solver_opts: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()
    direct_ecos: bool = True

    def opts_for(self, solver: str) -> dict[str, float]:
        return dict(dict(self.solver_opts).get(solver, ()))


_MIN_SLOTS = 4

#: the statuses whose forces are accepted (after the cone check)
SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
# ECOS exit flags → cvxpy's statuses (cvxpy 1.9 ecos_conif.ECOS.STATUS_MAP); any other flag (-2 numerics,
# -3 out of cone, -4 interrupted, -7 fatal) is a solver error, which cvxpy raises as SolverError.
ECOS_STATUS = {
    0: cp.OPTIMAL,
    1: cp.INFEASIBLE,
    2: cp.UNBOUNDED,
    10: cp.OPTIMAL_INACCURATE,
    11: cp.INFEASIBLE_INACCURATE,
    12: cp.UNBOUNDED_INACCURATE,
    -1: cp.USER_LIMIT,
}
_ECOS_FAILED = "Solver 'ECOS' failed. Try another solver, or solve with verbose=True for more information."


class EcosCones:
    """ECOS's cone data for `slots` points: min c·x s.t. h − G x ∈ K, x = (t, f) (1 + 3 slots), no equalities,
    K = Q(7 + 3 slots) × Q(4)^slots:

        s_0 = t,  s_1..6 = G f − W,  s_7.. = sqrt_w ∘ f       ‖[G f − W; sqrt_w ∘ f]‖ ≤ t (the norm objective)
        s = (κ n_i · f_i, f_i) for each i                     ‖f_i‖ ≤ κ n_i · f_i

    G is CSC: −1 at (0, 0), then 9 entries per force column j = 3i + k, rows ascending: 1..6 (−G[:, j]),
    7 + j (−sqrt_w_j), the cone head 7 + 3 slots + 4i (−κ n_ik) and its row + 1 + k (−1). The pattern
    depends only on the size, so it is built once; a frame only fills the values. cvxpy builds the same
    data for CompiledSocp (tested)."""

    def __init__(self, slots: int) -> None:
        s = self.slots = int(slots)
        j = np.arange(3 * s)
        head = 7 + 3 * s + 4 * (j // 3)
        rows = np.empty((3 * s, 9), dtype=np.int64)
        rows[:, :6] = np.arange(1, 7)
        rows[:, 6] = 7 + j
        rows[:, 7] = head
        rows[:, 8] = head + 1 + j % 3
        self.indices = np.r_[0, rows.ravel()]
        self.indptr = np.r_[0, 1 + 9 * np.arange(3 * s + 1)]
        self.shape = (7 + 7 * s, 1 + 3 * s)
        self.dims = {"l": 0, "q": [7 + 3 * s] + [4] * s, "e": 0}
        # One matrix whose values each solve replaces (a thread's own, see shared_cache): building a
        # csc_matrix per frame would check the format again each time.
        self._matrix = sparse.csc_matrix((np.zeros(len(self.indices)), self.indices, self.indptr), shape=self.shape)

    def values(
        self, g: np.ndarray, w: np.ndarray, sqrt_weight3: np.ndarray, normals: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c, G's CSC values, h) for G (6, 3 slots), W (6,), sqrt_w per coordinate (3 slots,), κ n (slots, 3)."""
        s = self.slots
        data = np.empty(1 + 27 * s)
        data[0] = -1.0
        cols = data[1:].reshape(3 * s, 9)
        np.negative(g.T, out=cols[:, :6])
        np.negative(sqrt_weight3, out=cols[:, 6])
        np.negative(normals.reshape(-1), out=cols[:, 7])
        cols[:, 8] = -1.0
        h = np.zeros(self.shape[0])
        np.negative(w, out=h[1:7])
        c = np.zeros(self.shape[1])
        c[0] = 1.0
        return c, data, h

    def cone_data(self, *frame: np.ndarray) -> dict[str, object]:
        """ecos.solve's arguments (c, G, h, dims) for a frame (see values), as new objects."""
        c, data, h = self.values(*frame)
        g = sparse.csc_matrix((data, self.indices.copy(), self.indptr.copy()), shape=self.shape)
        return {"c": c, "G": g, "h": h, "dims": {"l": 0, "q": list(self.dims["q"]), "e": 0}}

    def solve(self, *frame: np.ndarray, opts: dict[str, float]) -> tuple[str, np.ndarray | None]:
        """(cvxpy status, f (3 slots,) or None) from ecos.solve; SolverError where cvxpy would raise one."""
        c, data, h = self.values(*frame)
        self._matrix.data = data
        sol = ecos.solve(c, self._matrix, h, self.dims, **{"verbose": False, **opts})
        status = ECOS_STATUS.get(int(sol["info"]["exitFlag"]), cp.SOLVER_ERROR)
        if status == cp.SOLVER_ERROR:
            raise cp.error.SolverError(_ECOS_FAILED)
        if status not in SOLVED:  # no solution to report, as cvxpy leaves the variable's value None
            return status, None
        return status, np.array(sol["x"][1:], dtype=np.float64)


class _CvxpyForm:
    """The cvxpy expressions of the SOCP for `slots` points, with Parameters for all frame data."""

    def __init__(self, slots: int) -> None:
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
        self.objective = cp.Minimize(
            cp.norm(cp.hstack([self.g @ self.f - self.w, cp.multiply(self.sqrt_weight, self.f)]), 2)
        )
        self.constraints = [cp.SOC(cp.sum(cp.multiply(self.normals, forces), axis=1), forces, axis=1)]


class CompiledSocp:
    """The SOCP for a fixed number of slots and the frame being solved (set). solve('ECOS') with direct_ecos
    goes straight to ECOS on EcosCones' data; any other solver (or direct_ecos=False) through cvxpy, one
    cp.Problem per solver over shared expressions. Both forms are built on first use."""

    def __init__(self, slots: int, direct_ecos: bool = True) -> None:
        self.slots = slots
        self.direct_ecos = direct_ecos
        self.problems: dict[str, cp.Problem] = {}
        self._cones: EcosCones | None = None
        self._form: _CvxpyForm | None = None
        self._frame: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._stale = False  # the frame is not in the Parameters yet (written only when cvxpy solves)

    @property
    def cones(self) -> EcosCones:
        if self._cones is None:
            self._cones = EcosCones(self.slots)
        return self._cones

    @property
    def form(self) -> _CvxpyForm:
        if self._form is None:
            self._form = _CvxpyForm(self.slots)
        return self._form

    @property
    def f(self) -> cp.Variable:
        """The cvxpy variable (its value: the last cvxpy solve's, padded)."""
        return self.form.f

    def problem(self, solver: str) -> cp.Problem:
        """The cvxpy problem for `solver`, with the current frame in its Parameters."""
        form = self.form
        if self._stale:
            gp, w, sw, nn = self.padded()
            form.g.value, form.w.value, form.sqrt_weight.value, form.normals.value = gp, w, sw, nn
            self._stale = False
        if solver not in self.problems:
            prob = cp.Problem(form.objective, form.constraints)
            if not prob.is_dcp(dpp=True):  # guards the compile-once promise
                raise AssertionError("SOCP is not DPP")
            self.problems[solver] = prob
        return self.problems[solver]

    def set(self, g: np.ndarray, w: np.ndarray, sqrt_weight: np.ndarray, normals: np.ndarray) -> None:
        """The frame: G (6, 3n), W (6,), sqrt_w per point (n,), κ n (n, 3), n ≤ slots."""
        if normals.shape[0] > self.slots:
            raise ValueError(f"{normals.shape[0]} points for {self.slots} slots")
        self._frame = (g, w, sqrt_weight, normals)
        self._stale = True

    def padded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The frame over all slots: (G, W, sqrt_w per coordinate, κ n), padded with decoupled dummies
        (zero G, unit weight, any unit normal: f = 0 is the dummy's optimum whatever its cone)."""
        if self._frame is None:
            raise ValueError("no frame set")
        g, w, sqrt_weight, normals = self._frame
        n = normals.shape[0]
        if n == self.slots:
            return g, w, np.repeat(sqrt_weight, 3), normals
        gp = np.zeros((6, 3 * self.slots))
        gp[:, : 3 * n] = g
        sw = np.ones(3 * self.slots)
        sw[: 3 * n] = np.repeat(sqrt_weight, 3)
        nn = np.zeros((self.slots, 3))
        nn[:, 2] = 1.0
        nn[:n] = normals
        return gp, w, sw, nn

    def solve(self, solver: str, opts: dict[str, float]) -> tuple[str, np.ndarray | None]:
        """(status, f over all slots or None) for the frame set last."""
        if solver == "ECOS" and self.direct_ecos:
            return self.cones.solve(*self.padded(), opts=opts)
        prob = self.problem(solver)
        with warnings.catch_warnings():  # inaccurate results are reported through the status instead
            warnings.simplefilter("ignore")
            prob.solve(solver=solver, **opts)
        # A copy: the variable is shared by the per-solver problems, and the fallback overwrites its value.
        f = self.form.f.value
        return prob.status, (None if f is None else np.array(f, dtype=np.float64))


# Per thread: SocpConfig → (compiled, compilations, direct) of SocpSolver, for the last few configs.
_LOCAL = threading.local()
_SHARED_CONFIGS = 8


def shared_cache(config: SocpConfig) -> tuple[dict, dict, dict] | None:
    try:
        hash(config)
    except TypeError:  # e.g. lists in solver_opts: nothing to key on, so nothing shared
        return None
    caches: dict[SocpConfig, tuple[dict, dict, dict]] | None = getattr(_LOCAL, "caches", None)
    if caches is None:
        caches = _LOCAL.caches = {}
    if config not in caches:
        if len(caches) >= _SHARED_CONFIGS:
            caches.pop(next(iter(caches)))  # the oldest
        caches[config] = ({}, {}, {})
    return caches[config]


class FreshCache(dict):
    """An empty cache SocpSolver made itself (not one passed in), so it may take the shared one instead."""


def clear_shared_caches() -> None:
    """Forget this thread's shared compiled problems (SocpSolver(shared=True) builds them again)."""
    _LOCAL.caches = {}


def slots_for(n: int, max_points: int) -> int:
    """Power-of-two bucket ≥ n (at least _MIN_SLOTS), capped at max_points."""
    return int(min(max(_MIN_SLOTS, 1 << max(int(n) - 1, 0).bit_length()), max_points))
