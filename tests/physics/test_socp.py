"""Per-frame SOCP for real pseudo-forces (docs/design.md 5.7): grasp matrix signs, statics, cone, solver plumbing."""

from __future__ import annotations

from typing import Any

import ecos
import numpy as np
import pytest
from cvxpy.reductions.solvers.conic_solvers.ecos_conif import ECOS
from scipy.spatial.transform import Rotation

import physics.socp as socp
from physics.pads import PadModel
from physics.socp import (
    FrameSolution,
    FramesSolution,
    SocpInputs,
    SocpSolver,
    grasp_matrix,
    gravity_wrench,
    select_candidates,
    slots_for,
)
from physics.socp_problem import SocpConfig


def solve_frame(*args: Any, config: SocpConfig | None = None, **kw: Any) -> FrameSolution:
    """One frame through a solver of `config` (the module's calls in the form they were written)."""
    return SocpSolver(config or SocpConfig()).solve_frame(SocpInputs(*args, **kw))


def solve_frames(*args: Any, config: SocpConfig | None = None, **kw: Any) -> FramesSolution:
    return SocpSolver(config or SocpConfig()).solve_frames(SocpInputs(*args, **kw))


UP = np.array([0.0, 0.0, 1.0])
TRUE_IDX = [2, 7, 13]


def hand_pose(xyz=(0.01, 0.02, 0.15), euler=(0.3, -0.2, 0.5)) -> np.ndarray:
    return np.concatenate([xyz, Rotation.from_euler("xyz", euler).as_quat()])


def table_frame(n: int = 20, seed: int = 0):
    """n candidates on a table at z = 0 (normals up into the tool), 3 true compressive forces inside the cone."""
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-0.03, 0.03, (n, 2)), np.zeros(n)]
    normals = np.tile(UP, (n, 1))
    c = np.zeros(n)
    c[TRUE_IDX] = 1.0
    f_true = np.zeros((n, 3))
    f_true[TRUE_IDX] = [[0.3, 0.1, 2.0], [-0.2, 0.4, 1.5], [0.1, -0.3, 3.0]]  # ≤ 17° off the normal
    return pts, normals, c, f_true


def cone_violation(forces: np.ndarray, normals: np.ndarray, ratio: float = 2.0) -> float:
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return float(np.max(np.linalg.norm(forces, axis=1) - ratio * np.einsum("ij,ij->i", forces, unit)))


# --- grasp matrix and statics -------------------------------------------------------------------


def test_grasp_matrix_maps_unit_force_to_force_and_moment_in_g() -> None:
    # G turned 90° about world z: G's x is world y, G's y is world -x.
    pose = np.concatenate([[0.1, 0.0, 0.2], Rotation.from_euler("z", 90, degrees=True).as_quat()])
    point = np.array([[0.1, 0.0, 0.1]])  # 10 cm below the gripper origin
    w = grasp_matrix(point, pose) @ np.array([1.0, 0.0, 0.0])  # push along world +x
    # force in G: world x = -G y; moment r x f with r = (0, 0, -0.1) in G.
    np.testing.assert_allclose(w, [0.0, -1.0, 0.0, -0.1, 0.0, 0.0], atol=1e-12)


def test_grasp_matrix_matches_rigid_body_wrench_for_random_pose() -> None:
    rng = np.random.default_rng(3)
    pose = hand_pose(rng.normal(size=3) * 0.1, rng.uniform(-np.pi, np.pi, 3))
    pts, f = rng.normal(size=(5, 3)) * 0.05, rng.normal(size=(5, 3))
    rot = Rotation.from_quat(pose[3:]).as_matrix()
    force_w = f.sum(0)
    moment_w = np.cross(pts - pose[:3], f).sum(0)
    expected = np.r_[rot.T @ force_w, rot.T @ moment_w]
    np.testing.assert_allclose(grasp_matrix(pts, pose) @ f.ravel(), expected, atol=1e-12)


def test_hanging_tool_with_weight_term_gets_zero_contact_force() -> None:
    pts, normals, c, _ = table_frame()
    pose = hand_pose()
    mass, com = 0.25, np.array([0.005, -0.004, 0.08])
    w_tac = gravity_wrench(pose, mass, com)  # what the pads feel holding the tool in the air
    assert w_tac[:3] @ (Rotation.from_quat(pose[3:]).as_matrix().T @ UP) < 0  # the weight pulls the gripper down
    sol = solve_frame(pts, normals, c, pose, w_tac, mass=mass, com_world=com)
    assert sol.valid and sol.status == "optimal"
    assert np.abs(sol.forces).max() < 1e-7
    assert sol.residual_norm < 1e-7
    # Without the weight term the weight reads as a pull the cone cannot explain: no force, big residual.
    bare = solve_frame(pts, normals, c, pose, w_tac)
    assert np.abs(bare.forces).max() < 1e-6 * mass * 9.81
    assert bare.residual_norm == pytest.approx(np.linalg.norm(w_tac), rel=1e-6)


def test_pad_marker_wrench_of_a_contact_force_is_explained_by_that_force() -> None:
    """Contact force on the tool → in-hand displacement → marker loads → integrated wrench → SOCP → the force."""
    pad = PadModel.from_overall(4000.0, 4.0, 2.0, 10.0, 0.008)
    pose = np.r_[0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0]  # G = W orientation, 20 cm above the table
    tip = np.array([[0.004, -0.002, 0.0]])
    f = np.array([0.3, -0.2, 2.5])
    w_contact = grasp_matrix(tip, pose) @ f
    # Tool statics: contact + pads on tool (-K delta) = 0, and the pads read K delta.
    delta = np.linalg.solve(pad.stiffness(), w_contact)
    pressure, traction = pad.marker_loads(delta)
    w_tac = pad.wrench_from_loads(pressure, traction)
    np.testing.assert_allclose(w_tac, w_contact, atol=1e-10)
    sol = solve_frame(tip, UP[None], np.ones(1), pose, w_tac, config=SocpConfig(lam=1e-10))
    np.testing.assert_allclose(sol.forces[0], f, rtol=1e-5)


# --- the optimization ---------------------------------------------------------------------------


def test_three_known_forces_reproduce_the_wrench_and_total_force() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    mass, com = 0.2, np.array([0.0, 0.01, 0.09])
    w_tac = grasp_matrix(pts, pose) @ f_true.ravel() + gravity_wrench(pose, mass, com)
    target = w_tac - gravity_wrench(pose, mass, com)
    sol = solve_frame(pts, normals, c, pose, w_tac, mass=mass, com_world=com, config=SocpConfig(lam=3e-8))
    assert sol.valid and sol.solver == "ECOS" and sol.status == "optimal" and sol.reason == ""
    assert sol.residual_norm < 1e-6 * np.linalg.norm(target)
    np.testing.assert_allclose(sol.forces.sum(0), f_true.sum(0), rtol=1e-5)
    assert cone_violation(sol.forces, normals) < 1e-6 * np.abs(sol.forces).max()
    # The c = 0 points carry next to nothing: the regularizer puts the load where contact is likely.
    others = np.setdiff1d(np.arange(len(pts)), TRUE_IDX)
    assert np.linalg.norm(sol.forces[others], axis=1).sum() < 1e-2 * np.linalg.norm(f_true, axis=1).sum()


def test_every_solution_stays_in_the_cone() -> None:
    pts, normals, c, _ = table_frame(seed=1)
    rng = np.random.default_rng(5)
    tilted = normals + rng.normal(scale=0.3, size=normals.shape)  # cones that point every which way
    solver = SocpSolver()
    for _ in range(8):
        sol = solver.solve_frame(
            SocpInputs(pts, tilted, rng.uniform(0, 1, len(pts)), hand_pose(), rng.normal(size=6) * 3)
        )
        assert sol.valid
        assert cone_violation(sol.forces, tilted) <= 1e-6 * max(1.0, np.abs(sol.forces).max())


def test_tensile_wrench_cannot_be_explained() -> None:
    pts, normals, c, _ = table_frame()
    pose = hand_pose()
    rot = Rotation.from_quat(pose[3:]).as_matrix()
    pull = np.r_[rot.T @ np.array([0.0, 0.0, -5.0]), np.zeros(3)]  # the table would have to pull the tool down
    sol = solve_frame(pts, normals, np.ones(len(pts)), pose, pull)
    assert sol.valid  # solved fine: it is the physics that says no
    assert np.abs(sol.forces).max() < 1e-6 * 5.0
    assert sol.residual_norm == pytest.approx(5.0, rel=1e-6)
    assert cone_violation(sol.forces, normals) < 1e-6


def test_larger_lambda_shrinks_forces() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w_tac = grasp_matrix(pts, pose) @ f_true.ravel()
    energy = []
    for lam in (1e-6, 1e-3, 1e-1, 10.0):
        sol = solve_frame(pts, normals, np.ones(len(pts)), pose, w_tac, config=SocpConfig(lam=lam))
        energy.append(float(np.sum(sol.forces**2)))
    assert all(a > b for a, b in zip(energy, energy[1:], strict=False))
    assert energy[-1] < 0.2 * energy[0]


def test_zero_probability_twin_gets_eps_over_one_plus_eps_of_the_load() -> None:
    pts, normals, c, f_true = table_frame()
    idx = np.array(TRUE_IDX)
    pts2, normals2 = np.r_[pts[idx], pts[idx]], np.r_[normals[idx], normals[idx]]  # each contact + a c=0 twin
    c2 = np.r_[np.ones(3), np.zeros(3)]
    pose = hand_pose()
    w_tac = grasp_matrix(pts[idx], pose) @ f_true[idx].ravel()
    cfg = SocpConfig(lam=1e-3, eps=1e-3)
    sol = solve_frame(pts2, normals2, c2, pose, w_tac, config=cfg)
    # Identical columns and cones: the split minimizing Σ ‖f‖²/(c+ε) is proportional to c + ε.
    ratio = np.linalg.norm(sol.forces[3:], axis=1) / np.linalg.norm(sol.forces[:3], axis=1)
    np.testing.assert_allclose(ratio, cfg.eps / (1.0 + cfg.eps), rtol=1e-2)


# --- degenerate frames and solver plumbing -----------------------------------------------------------


def test_degenerate_frames_are_invalid_with_a_reason() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    bad = w.copy()
    bad[2] = np.nan
    sol = solve_frame(pts, normals, c, pose, bad)
    assert not sol.valid and "w_tac" in sol.reason and sol.status == "invalid_input"
    assert sol.forces.shape == (len(pts), 3) and not sol.forces.any()
    empty = solve_frame(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), pose, w)
    assert not empty.valid and "no candidate" in empty.reason and empty.forces.shape == (0, 3)
    # In a batch, the degenerate frames are flagged and the good one is solved.
    frames = solve_frames(
        np.stack([pts] * 3),
        np.stack([normals] * 3),
        np.stack([c, np.zeros_like(c), c]),
        np.stack([pose] * 3),
        np.stack([w, w, bad]),
    )
    assert frames.valid.tolist() == [True, False, False]
    assert frames.status.tolist()[1:] == ["no_candidates", "invalid_input"]
    assert frames.forces[0, TRUE_IDX].any() and not frames.forces[1:].any()


def test_missing_primary_solver_falls_back_to_clarabel() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    sol = solve_frame(pts, normals, c, pose, w, config=SocpConfig(solver="NOT_A_SOLVER"))
    assert sol.valid and sol.solver == "CLARABEL" and sol.status == "optimal"
    assert "NOT_A_SOLVER" in sol.reason


@pytest.mark.parametrize("direct", [True, False])
def test_ecos_failure_falls_back_and_matches_ecos(monkeypatch: pytest.MonkeyPatch, direct: bool) -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    cfg = SocpConfig(direct_ecos=direct)
    reference = solve_frame(pts, normals, c, pose, w, config=cfg)
    assert reference.solver == "ECOS"
    fatal = {"info": {"exitFlag": -7, "timing": {"tsolve": 0.0, "tsetup": 0.0}, "iter": 0}}  # ECOS_FATAL
    if direct:  # the direct path calls ecos.solve itself
        monkeypatch.setattr(ecos, "solve", lambda *a, **k: fatal)
    else:
        monkeypatch.setattr(ECOS, "solve_via_data", lambda self, *a, **k: fatal)
    sol = solve_frame(pts, normals, c, pose, w, config=cfg)
    assert sol.valid and sol.solver == "CLARABEL" and "ECOS" in sol.reason
    np.testing.assert_allclose(sol.forces, reference.forces, atol=1e-4 * np.abs(reference.forces).max())
    # No fallback: the frame is invalid, with the failure recorded, and nothing raises.
    none = solve_frame(pts, normals, c, pose, w, config=SocpConfig(fallback=None, direct_ecos=direct))
    assert not none.valid and none.solver == "" and "SolverError" in none.reason


@pytest.mark.parametrize(
    ("flag", "status"),
    [
        (10, "optimal_inaccurate"),
        (-1, "user_limit"),
        (1, "infeasible"),
        (12, "unbounded_inaccurate"),
        (-2, "solver_error"),
        (-3, "solver_error"),
        (-4, "solver_error"),
        (99, "solver_error"),
    ],
)
def test_ecos_exit_flags_map_to_cvxpy_statuses(monkeypatch: pytest.MonkeyPatch, flag: int, status: str) -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    clean = solve_frame(pts, normals, c, pose, w)
    real_solve = ecos.solve

    def flagged(*args, **kwargs):
        sol = real_solve(*args, **kwargs)
        sol["info"]["exitFlag"] = flag
        return sol

    monkeypatch.setattr(ecos, "solve", flagged)
    alone = solve_frame(pts, normals, c, pose, w, config=SocpConfig(fallback=None))
    backed = solve_frame(pts, normals, c, pose, w)
    if status == "optimal_inaccurate":  # kept (the cone check passes), but Clarabel gets a try for a clean one
        assert alone.valid and alone.status == status and alone.solver == "ECOS"
        np.testing.assert_array_equal(alone.forces, clean.forces)
        assert backed.valid and backed.status == "optimal" and backed.solver == "CLARABEL"
        assert "ECOS: status optimal_inaccurate" in backed.reason
        return
    assert not alone.valid and alone.solver == "" and not alone.forces.any()
    if status == "solver_error":  # cvxpy raises SolverError for these, and so does the direct path
        assert alone.status == "solver_error" and "ECOS: SolverError" in alone.reason
    else:
        assert alone.status == status and f"ECOS: status {status}" in alone.reason
    assert backed.valid and backed.status == "optimal" and backed.solver == "CLARABEL"
    np.testing.assert_allclose(backed.forces, clean.forces, atol=1e-4 * np.abs(clean.forces).max())


def test_cvxpy_path_compiles_once_per_size_and_reuses_cvxpy_cache() -> None:
    pts, normals, c, f_true = table_frame(n=40)
    pose = hand_pose()
    solver = SocpSolver(SocpConfig(direct_ecos=False), shared=False)
    w = grasp_matrix(pts[:20], pose) @ f_true[:20].ravel()
    solver.solve_frame(SocpInputs(pts[:20], normals[:20], c[:20], pose, w))
    prob = solver.compiled[32].problem("ECOS")
    assert prob.is_dcp(dpp=True)
    cached = prob._cache.param_prog  # cvxpy's parameter → cone-data map (private, checked to pin reuse)
    assert cached is not None
    for k in range(4):
        solver.solve_frame(SocpInputs(pts[: 17 + k], normals[: 17 + k], c[: 17 + k], pose, w * (1 + k)))
        solver.solve_frame(SocpInputs(pts, normals, c, pose, w))
    assert solver.compilations == {32: 1, 64: 1} and solver.direct == {}
    assert solver.compiled[32].problem("ECOS")._cache.param_prog is cached


def test_direct_ecos_builds_once_per_size_and_never_compiles_cvxpy() -> None:
    pts, normals, c, f_true = table_frame(n=40)
    pose = hand_pose()
    solver = SocpSolver(shared=False)
    w = grasp_matrix(pts[:20], pose) @ f_true[:20].ravel()
    sizes = (17, 18, 19, 20, 40)
    for n in sizes:
        sol = solver.solve_frame(SocpInputs(pts[:n], normals[:n], c[:n], pose, w))
        assert sol.valid and sol.solver == "ECOS" and sol.status == "optimal"
    assert set(solver.direct) == set(sizes)  # exact sizes, no padding
    built = {n: solver.direct[n].cones for n in sizes}
    for k in range(3):
        for n in sizes:
            solver.solve_frame(SocpInputs(pts[:n], normals[:n], c[:n], pose, w * (1 + k)))
    assert all(solver.direct[n].cones is built[n] for n in sizes)
    assert all(solver.direct[n]._form is None for n in sizes)  # no cvxpy expressions were even built
    assert solver.compiled == {} and solver.compilations == {}


def test_solvers_of_an_equal_config_share_compiled_problems_per_thread() -> None:
    import threading

    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    c = np.linspace(1.0, 0.05, len(c))  # all candidates, so solve_frames solves the same frame
    cfg = SocpConfig(lam=1.234e-3)  # a config no other test uses
    socp.clear_shared_caches()
    first = SocpSolver(cfg)
    a = first.solve_frame(SocpInputs(pts, normals, c, pose, w))
    compiled = first.direct[len(pts)]
    # A new solver per block (as stages.label_real builds them) finds the problems already built.
    second = SocpSolver(SocpConfig(lam=1.234e-3))
    assert second.direct is first.direct and second.compiled is first.compiled
    b = second.solve_frame(SocpInputs(pts, normals, c, pose, w))
    assert second.direct[len(pts)] is compiled
    np.testing.assert_array_equal(a.forces, b.forces)
    frames = solve_frames(pts[None], normals[None], c[None], pose[None], w[None], config=cfg)
    np.testing.assert_array_equal(frames.forces[0], a.forces)
    assert set(first.direct) == {len(pts)}
    # Not shared: another config, shared=False, caches passed in, another thread.
    assert SocpSolver(SocpConfig(lam=2e-3)).direct is not first.direct
    assert SocpSolver(cfg, shared=False).direct == {}
    own: dict = {}
    assert SocpSolver(cfg, direct=own).direct is own
    other: list[SocpSolver] = []
    thread = threading.Thread(target=lambda: other.append(SocpSolver(cfg)))
    thread.start()
    thread.join()
    assert other[0].direct is not first.direct and other[0].direct == {}
    socp.clear_shared_caches()
    assert SocpSolver(cfg).direct is not first.direct


def objective(sol, pts, c, pose, w, cfg: SocpConfig) -> float:
    r = grasp_matrix(pts, pose) @ sol.forces.ravel() - w
    return float(r @ r + cfg.lam * np.sum(np.sum(sol.forces**2, axis=1) / (c + cfg.eps)))


def test_padding_does_not_change_the_solution(monkeypatch: pytest.MonkeyPatch) -> None:
    """Dummies decouple (zero G column, own penalty, own cone): their optimal force is 0 and the real points
    see the same problem. The optimal value is pinned to the gap tolerance; the argmin, on this flat
    (λ = 1e-3) objective, to ~1e-5. Padding is the cvxpy path's (slot buckets); the direct ECOS path solves
    the exact size, and pads the same way when asked to."""
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel() + np.r_[0.1, -0.2, 0.0, 0.01, 0.0, -0.005]
    cfg = SocpConfig()
    exact = SocpSolver(SocpConfig(max_points=20, direct_ecos=False), shared=False)  # 20 slots: no dummies
    padded = SocpSolver(SocpConfig(max_points=64, direct_ecos=False), shared=False)  # 32 slots: 12 dummies
    direct = SocpSolver(SocpConfig(max_points=64), shared=False)  # direct ECOS: 20, exact
    a = exact.solve_frame(SocpInputs(pts, normals, c, pose, w))
    b = padded.solve_frame(SocpInputs(pts, normals, c, pose, w))
    e = direct.solve_frame(SocpInputs(pts, normals, c, pose, w))
    monkeypatch.setattr(socp, "slots_for", lambda n, max_points: max_points)  # 64 slots: 44 dummies
    wide = SocpSolver(SocpConfig(max_points=64, direct_ecos=False), shared=False)
    d = wide.solve_frame(SocpInputs(pts, normals, c, pose, w))
    assert a.status == b.status == d.status == e.status == "optimal"
    assert a.solver == b.solver == d.solver == e.solver == "ECOS"
    assert set(exact.compiled) == {20} and set(padded.compiled) == {32} and set(wide.compiled) == {64}
    assert set(direct.direct) == {20} and direct.compiled == {}
    scale = np.abs(a.forces).max()
    for solver, sol in ((padded, b), (wide, d)):
        (compiled,) = solver.compiled.values()
        dummies = compiled.f.value[3 * len(pts) :]
        assert np.abs(dummies).max() < 1e-5  # normalized units (‖W‖ = 1): interior-point slack at the apex
        assert objective(sol, pts, c, pose, w, cfg) == pytest.approx(objective(a, pts, c, pose, w, cfg), rel=1e-7)
        np.testing.assert_allclose(sol.forces, a.forces, atol=5e-5 * scale)
    assert objective(e, pts, c, pose, w, cfg) == pytest.approx(objective(a, pts, c, pose, w, cfg), rel=1e-7)
    np.testing.assert_allclose(e.forces, a.forces, atol=1e-5 * scale)
    # The direct path padded to 32 slots: dummies at 0, the real points' forces unchanged.
    (same,) = direct.direct.values()
    wide_direct = socp.CompiledSocp(32, direct_ecos=True)
    wide_direct.set(*same._frame)
    status, f = wide_direct.solve("ECOS", {})
    assert status == "optimal" and np.abs(f[3 * len(pts) :]).max() < 1e-5
    np.testing.assert_allclose(f[: 3 * len(pts)].reshape(-1, 3) * np.linalg.norm(w), e.forces, atol=5e-5 * scale)


def test_slot_buckets() -> None:
    assert [slots_for(n, 64) for n in (1, 4, 5, 8, 9, 32, 33, 64)] == [4, 4, 8, 8, 16, 32, 64, 64]
    assert slots_for(20, 20) == 20


def test_candidate_selection_is_deterministic_and_capped() -> None:
    prob = np.array([[0.2, 0.9, 0.9, 0.0, 0.5, 0.9]])
    np.testing.assert_array_equal(select_candidates(prob, 2), [[False, True, True, False, False, False]])
    np.testing.assert_array_equal(select_candidates(prob, 10), prob > 0)  # c = 0 is not a candidate
    # A frame with more than max_points candidates solves the top-c ones and zeroes the rest.
    pts, normals, c, f_true = table_frame(n=70)
    c = np.linspace(1.0, 0.01, 70)
    pose = hand_pose()
    sol = solve_frame(pts, normals, c, pose, grasp_matrix(pts[:3], pose) @ f_true[TRUE_IDX].ravel())
    assert sol.valid and "kept 64 of 70" in sol.reason
    assert not sol.forces[64:].any()


def test_malformed_shapes_are_invalid_not_raised() -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    sol = solve_frame(pts, normals[:5], c, pose, w)
    assert not sol.valid and sol.status == "invalid_input" and "normals" in sol.reason
    sol = solve_frame(pts, normals, c, pose[:6], w)
    assert not sol.valid and "hand_pose" in sol.reason
    sol = solve_frame(pts, normals, c, np.r_[pose[:3], 0.0, 0.0, 0.0, 0.0], w)
    assert not sol.valid and "quaternion" in sol.reason


# --- acceptance: against an independent formulation ---------------------------------------------


def _objective(g: np.ndarray, w: np.ndarray, f: np.ndarray, c: np.ndarray, lam: float, eps: float) -> float:
    return float(np.sum((g @ f.reshape(-1) - w) ** 2) + lam * np.sum(np.sum(f**2, axis=1) / (c + eps)))


@pytest.mark.parametrize("seed", range(6))
def test_objective_matches_an_independent_clarabel_solve(seed: int) -> None:
    import cvxpy as cp

    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(14, 40))
    pts, normals, _, _ = table_frame(n, seed)
    c = rng.uniform(0.0, 1.0, n)
    pose = hand_pose(euler=tuple(rng.uniform(-0.5, 0.5, 3)))
    g = grasp_matrix(pts, pose)
    f_true = np.zeros((n, 3))
    f_true[:, 2] = rng.uniform(0.0, 2.0, n) * (c > 0.5)
    w = g @ f_true.reshape(-1) + rng.normal(0, 0.05, 6)  # slightly inconsistent, as measurements are
    cfg = SocpConfig(lam=1e-3, eps=1e-3, fallback=None)
    sol = solve_frame(pts, normals, c, pose, w, config=cfg)
    assert sol.valid and sol.solver == "ECOS"

    f = cp.Variable((n, 3))
    cons = [cp.norm(f[i]) <= 2 * (f[i] @ normals[i]) for i in range(n)]
    obj = cp.sum_squares(g @ cp.vec(f, order="C") - w) + cfg.lam * cp.sum(
        cp.multiply(1.0 / (c + cfg.eps), cp.sum(cp.square(f), axis=1))
    )
    ref = cp.Problem(cp.Minimize(obj), cons)
    ref.solve(solver="CLARABEL")
    ours = _objective(g, w, sol.forces, c, cfg.lam, cfg.eps)
    assert ours == pytest.approx(ref.value, rel=1e-4, abs=1e-9)
    assert cone_violation(sol.forces, normals) <= 1e-6


def random_frame(n: int, seed: int):
    """n candidates on a bumpy table with tilted normals, random c, and a slightly inconsistent wrench."""
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-0.04, 0.04, (n, 2)), rng.uniform(-0.003, 0.003, n)]
    normals = UP + rng.normal(scale=0.2, size=(n, 3))
    c = rng.uniform(0.0, 1.0, n) * (rng.uniform(size=n) < 0.7)
    pose = hand_pose(euler=tuple(rng.uniform(-0.6, 0.6, 3)))
    f_true = np.zeros((n, 3))
    on = rng.choice(n, size=max(1, n // 4), replace=False)
    f_true[on] = np.c_[rng.normal(scale=0.3, size=(len(on), 2)), rng.uniform(0.5, 3.0, len(on))]
    g = grasp_matrix(pts, pose)
    w = g @ f_true.ravel() + rng.normal(0, 0.05, 6)
    return pts, normals, c, pose, w


@pytest.mark.parametrize("n", [1, 3, 7, 16, 21, 33, 64])
def test_direct_ecos_matches_the_cvxpy_path(n: int) -> None:
    """The direct path against cvxpy's ECOS on random frames: at the same size (max_points = n, so cvxpy
    does not pad) the cone data are the same and so is the answer; against cvxpy's padded bucket the two
    are different ECOS runs on equivalent problems, equal in the objective, and in the forces to what ECOS's
    default tolerances leave of this flat (λ = 1e-3) objective's argmin (~1e-4 of the largest force here)."""
    cfg = SocpConfig(fallback=None)
    direct = SocpSolver(cfg, shared=False)
    same_size = SocpSolver(SocpConfig(fallback=None, direct_ecos=False, max_points=n), shared=False)
    padded = SocpSolver(SocpConfig(fallback=None, direct_ecos=False), shared=False)
    for seed in range(4):
        pts, normals, c, pose, w = random_frame(n, 1000 * n + seed)
        a = direct.solve_frame(SocpInputs(pts, normals, c, pose, w))
        b = same_size.solve_frame(SocpInputs(pts, normals, c, pose, w))
        p = padded.solve_frame(SocpInputs(pts, normals, c, pose, w))
        assert a.valid and b.valid and p.valid and a.solver == b.solver == p.solver == "ECOS"
        assert a.status == b.status == p.status == "optimal" and a.reason == b.reason == ""
        scale = np.abs(b.forces).max()
        np.testing.assert_allclose(a.forces, b.forces, rtol=0, atol=1e-5 * scale)
        assert objective(a, pts, c, pose, w, cfg) == pytest.approx(objective(b, pts, c, pose, w, cfg), rel=1e-6)
        assert a.residual_norm == pytest.approx(b.residual_norm, rel=1e-6, abs=1e-12)
        assert objective(a, pts, c, pose, w, cfg) == pytest.approx(objective(p, pts, c, pose, w, cfg), rel=1e-6)
        np.testing.assert_allclose(a.forces, p.forces, rtol=0, atol=3e-4 * scale)
        assert cone_violation(a.forces, normals) <= 1e-6 * max(1.0, np.abs(a.forces).max())
    assert set(direct.direct) == {n} and direct.compiled == {}
    assert set(same_size.compiled) == {n} and set(padded.compiled) == {slots_for(n, 64)}


@pytest.mark.parametrize("n", [1, 5, 20])
def test_direct_cone_data_is_the_data_cvxpy_builds(n: int) -> None:
    import cvxpy as cp
    from cvxpy.reductions.solvers.conic_solvers.conic_solver import ConicSolver
    from cvxpy.reductions.solvers.conic_solvers.ecos_conif import dims_to_solver_dict

    rng = np.random.default_rng(n)
    frame = (rng.normal(size=(6, 3 * n)), rng.normal(size=6), rng.uniform(0.01, 2.0, n), rng.normal(size=(n, 3)))
    compiled = socp.CompiledSocp(n)
    compiled.set(*frame)
    ours = compiled.cones.cone_data(*compiled.padded())
    data, _, _ = compiled.problem("ECOS").get_problem_data(cp.ECOS)
    assert data["A"] is None and data["b"] is None  # no equalities either way
    assert ours["dims"] == dims_to_solver_dict(data[ConicSolver.DIMS])
    np.testing.assert_array_equal(ours["c"], data["c"])
    np.testing.assert_allclose(ours["h"], data["h"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ours["G"].toarray(), data["G"].toarray(), rtol=0, atol=1e-15)
    # Values refilled per frame; the pattern (and ecos's view of it) is not disturbed by solving.
    indices, indptr = compiled.cones.indices.copy(), compiled.cones.indptr.copy()
    first = compiled.solve("ECOS", {})
    second = compiled.solve("ECOS", {})
    np.testing.assert_array_equal(first[1], second[1])
    np.testing.assert_array_equal(compiled.cones.indices, indices)
    np.testing.assert_array_equal(compiled.cones.indptr, indptr)


def test_solver_options_reach_ecos(monkeypatch: pytest.MonkeyPatch) -> None:
    pts, normals, c, f_true = table_frame()
    pose = hand_pose()
    w = grasp_matrix(pts, pose) @ f_true.ravel()
    seen: list[dict] = []
    real_solve = ecos.solve

    def recording(*args, **kwargs):
        seen.append(kwargs)
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(ecos, "solve", recording)
    cfg = SocpConfig(solver_opts=(("ECOS", (("max_iters", 3),)),), fallback=None)
    sol = solve_frame(pts, normals, c, pose, w, config=cfg)
    assert seen == [{"verbose": False, "max_iters": 3}]
    assert not sol.valid and sol.status == "user_limit" and "ECOS: status user_limit" in sol.reason


def test_zero_wrench_gives_zero_forces() -> None:
    pts, normals, c, _ = table_frame()
    sol = solve_frame(pts, normals, c, hand_pose(), np.zeros(6))
    assert sol.valid and np.array_equal(sol.forces, np.zeros_like(sol.forces))
