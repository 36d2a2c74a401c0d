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
  norm (same minimizer; see EcosCones / CompiledSocp). The optimal value is accurate to ~1e-8; the forces,
  on an objective as flat as λ = 1e-3 makes it, to ~1e-5 of the largest force (up to ~1e-4 on random
  frames with tilted cones, tested), and points the optimum puts at the cone apex keep ~1e-6 (relative)
  of interior-point slack. ECOS returns optimal_inaccurate
  for λ ≲ 1e-8; Clarabel then takes over.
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

import math
import threading
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import ecos
import numpy as np
from scipy import sparse

from physics.rotations import quat_to_matrix

GRAVITY = 9.81
_MIN_SLOTS = 4
# Accepted cone violation (‖f‖ − κ f·n) on the normalized problem (‖W‖ = 1): the solvers stop at ~1e-8
# feasibility, so anything much larger means a broken solution, not a tolerance.
_CONE_TOL = 1e-6
# A wrench no gripper of this kind carries (N, N m): a GelSight grasp holds a few N. Beyond this the
# input is broken (a sensor model 1e300 stiff), and solving it would only return scaled garbage.
MAX_WRENCH = 1e4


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


def _rotation_t(q: np.ndarray) -> np.ndarray:
    """R^T (world → G) of one quaternion xyzw: quat_to_matrix's formula on Python floats (a 3x3 in numpy's
    vector ops costs more than the whole grasp matrix); quat_to_matrix itself for a zero or non-finite q."""
    x, y, z, w = q.tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (norm > 0.0 and math.isfinite(norm)):
        return quat_to_matrix(q).T
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return np.array([
        [1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)],
        [2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)],
        [2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)],
    ])  # fmt: skip


def grasp_matrix(points_world: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """G (6, 3n): world-frame point forces at world points (n, 3) → wrench on the gripper in G about its origin."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    pose = np.asarray(hand_pose, dtype=np.float64)
    rot_t = _rotation_t(pose[3:7])  # world → G
    r = (pts - pose[:3]) @ rot_t.T  # (n, 3) in G
    # G[:, 3i + k] = [R^T e_k ; [r_i]x R^T e_k], written row by row: out[a, i, k]
    out = np.empty((6, len(pts), 3))
    out[:3] = rot_t[:, None, :]
    rx, ry, rz = r[:, 0:1], r[:, 1:2], r[:, 2:3]
    np.subtract(ry * rot_t[2], rz * rot_t[1], out=out[3])
    np.subtract(rz * rot_t[0], rx * rot_t[2], out=out[4])
    np.subtract(rx * rot_t[1], ry * rot_t[0], out=out[5])
    return out.reshape(6, 3 * len(pts))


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

_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
# ECOS exit flags → cvxpy's statuses (cvxpy 1.9 ecos_conif.ECOS.STATUS_MAP); any other flag (-2 numerics,
# -3 out of cone, -4 interrupted, -7 fatal) is a solver error, which cvxpy raises as SolverError.
ECOS_STATUS = {0: cp.OPTIMAL, 1: cp.INFEASIBLE, 2: cp.UNBOUNDED, 10: cp.OPTIMAL_INACCURATE,
               11: cp.INFEASIBLE_INACCURATE, 12: cp.UNBOUNDED_INACCURATE, -1: cp.USER_LIMIT}  # fmt: skip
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
        # One matrix whose values each solve replaces (a thread's own, see _shared_cache): building a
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
        if status not in _OK:  # no solution to report, as cvxpy leaves the variable's value None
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


def _shared_cache(config: SocpConfig) -> tuple[dict, dict, dict] | None:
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


class _DefaultCache(dict):
    """An empty cache SocpSolver made itself (not one passed in), so it may take the shared one instead."""


def clear_shared_caches() -> None:
    """Forget this thread's shared compiled problems (SocpSolver(shared=True) builds them again)."""
    _LOCAL.caches = {}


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


def _first_non_finite(
    pts: np.ndarray, nrm: np.ndarray, c: np.ndarray, pose: np.ndarray, w: np.ndarray, mass: object,
    com: np.ndarray | None,
) -> str:
    """'' when every input is finite, else 'non-finite values in <name>' for the first one that is not."""
    try:  # one sum: NaN and inf propagate (inf − inf is NaN); only if it is not finite, look closer
        total = float(pts.sum() + nrm.sum() + c.sum() + pose.sum() + w.sum()) + float(mass)  # type: ignore[arg-type]
        if com is not None:
            total += float(com.sum())
        if math.isfinite(total):
            return ""
    except (TypeError, ValueError):
        pass
    arrays = {"points": pts, "normals": nrm, "prob": c, "hand_pose": pose, "w_tac": w, "mass": mass, "com": com}
    for name, arr in arrays.items():
        if arr is None:
            continue
        try:
            finite = bool(np.all(np.isfinite(arr)))  # type: ignore[arg-type]
        except TypeError:
            return f"{name} is not a number"
        if not finite:
            return f"non-finite values in {name}"
    return ""  # finite values whose sum overflowed


def slots_for(n: int, max_points: int) -> int:
    """Power-of-two bucket ≥ n (at least _MIN_SLOTS), capped at max_points."""
    return int(min(max(_MIN_SLOTS, 1 << max(int(n) - 1, 0).bit_length()), max_points))


@dataclass
class SocpSolver:
    """Solves frames with compiled problems cached by size: `direct` holds the direct-ECOS problems by
    candidate count, `compiled` the cvxpy ones by slot bucket, `compilations` counts those builds per
    bucket. shared: take this thread's caches for an equal config (see _shared_cache), so building a
    SocpSolver per block compiles nothing after the first; shared=False (or caches passed in) keeps
    this solver's own."""

    config: SocpConfig = field(default_factory=SocpConfig)
    compiled: dict[int, CompiledSocp] = field(default_factory=_DefaultCache)
    compilations: dict[int, int] = field(default_factory=_DefaultCache)
    direct: dict[int, CompiledSocp] = field(default_factory=_DefaultCache)
    shared: bool = True

    def __post_init__(self) -> None:
        if self.shared and all(type(d) is _DefaultCache for d in (self.compiled, self.compilations, self.direct)):
            cache = _shared_cache(self.config)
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

        def invalid(status: str, reason: str) -> FrameSolution:
            return FrameSolution(np.zeros((n, 3)), status, "", float("nan"), False, reason)

        if n == 0:
            return invalid("no_candidates", "no candidate points")
        bad = _first_non_finite(pts, nrm, c, pose, w_tac, mass, com)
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
        mass = float(mass)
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
            return invalid("implausible_wrench", f"|W| = {max(w_norm, scale):.3g} exceeds {MAX_WRENCH:g} (N, N m): "
                                                 "not a tactile wrench (check the sensor model and calibration)")
        if scale <= 1e-12 * (w_norm + grav_norm):
            # Nothing to explain (e.g. a tool hanging in the air): the strictly convex objective's exact
            # optimum is f = 0, which an interior-point solver would only approach to its tolerance.
            return FrameSolution(np.zeros((n, 3)), cp.OPTIMAL, "exact", 0.0, True, "zero target wrench")
        unit_n = nrm / np.sqrt(norms2)[:, None]
        sqrt_w = np.sqrt(cfg.lam / (np.maximum(c, 0.0) + cfg.eps))
        m = len(c)

        solvers = [cfg.solver] + ([cfg.fallback] if cfg.fallback and cfg.fallback != cfg.solver else [])
        best: tuple[str, str, np.ndarray] | None = None
        last_status = "solver_error"
        frame = (g, target / scale, sqrt_w, cfg.cone_ratio * unit_n)
        for name in solvers:
            try:
                compiled = self.problem_for(name, m)
                compiled.set(*frame)
            except Exception as exc:  # noqa: BLE001 - a frame must never take the run down
                notes.append(f"{name}: setup failed: {type(exc).__name__}: {exc}")
                continue
            try:
                status, f = compiled.solve(name, cfg.opts_for(name))
            except Exception as exc:  # noqa: BLE001 - SolverError, ValueError from solver interfaces, ...
                notes.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            last_status = status
            if status not in _OK or f is None or not np.isfinite(f).all():
                notes.append(f"{name}: status {status}")
                continue
            f = f[: 3 * m].reshape(m, 3)
            along = cfg.cone_ratio * np.einsum("ij,ij->i", f, unit_n)
            violation = float((np.sqrt(np.einsum("ij,ij->i", f, f)) - along).max())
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
        f = f * scale
        r = g @ f.reshape(-1) - target
        residual = math.sqrt(float(r @ r))
        if keep is None:
            forces = f
        else:
            forces = np.zeros((n, 3))
            forces[keep] = f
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
    """One-off convenience (compiled problems are shared per config and thread, see SocpSolver)."""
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
    """All frames with one SocpSolver (compiled problems shared per config and thread)."""
    solver = SocpSolver(config or SocpConfig())
    return solver.solve_frames(points_world, normals_world, prob, hand_pose, w_tac, mass, com_world, min_prob)
