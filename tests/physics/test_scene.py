"""Dynamics scene (physics.scene): statics, pad-model consistency, shear patterns, stability, determinism.

Episodes are short; simulations shared by several tests are computed once per module.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from physics.environment import Environment
from physics.pads import PAD_AXES, marker_grid
from physics.scene import (
    EpisodeRecord,
    EpisodeSpec,
    SceneConfig,
    SimulationUnstable,
    draw_episode,
    plan_trajectories,
    rest_grasp,
    spatial_inertia,
)
from physics.simulation import simulate_episode
from physics.tasks import APPROACH_S, HOLD_S, PRESS_S, TASKS, quat_to_matrix
from physics.tools import CATEGORIES, ToolGeometry, build_tool

RANGES = {
    "scraper": dict(
        handle_length=(0.08, 0.12),
        handle_width=(0.012, 0.02),
        handle_thickness=(0.008, 0.014),
        blade_width=(0.04, 0.09),
        blade_height=(0.03, 0.06),
        blade_thickness=(0.0015, 0.003),
        edge_height=(0.003, 0.006),
    ),
    "crayon": dict(
        body_length=(0.06, 0.09),
        radius=(0.004, 0.006),
        tip_length=(0.008, 0.015),
        tip_radius_ratio=(0.2, 0.4),
        tip_offset_ratio=(0.0, 0.5),
    ),
    "peeler": dict(
        handle_length=(0.08, 0.11),
        handle_radius=(0.006, 0.009),
        arm_length=(0.025, 0.04),
        arm_spread=(20.0, 35.0),
        blade_height=(0.008, 0.012),
        blade_thickness=(0.001, 0.002),
    ),
}
TABLE = Environment(table_z=0.01)
CARROT = Environment(table_z=0.0, cylinder_radius=0.02, cylinder_half_length=0.07, cylinder_x=0.01, cylinder_y=-0.02)
G = 9.81
DRAG_START = HOLD_S + APPROACH_S + PRESS_S  # when the stroke of a scrape/press script begins

_TOOLS: dict[tuple, ToolGeometry] = {}


def make_tool(category: str, pick: str = "mid", density: float = 1500.0, **fixed: float) -> ToolGeometry:
    """A deterministic tool with every dimension at the low end, middle or high end of its range."""
    key = (category, pick, density, tuple(sorted(fixed.items())))
    if key not in _TOOLS:
        frac = {"lo": 0.0, "mid": 0.5, "hi": 1.0}[pick]
        dims = {k: lo + frac * (hi - lo) for k, (lo, hi) in RANGES[category].items()}
        dims.update(fixed)
        _TOOLS[key] = build_tool(
            category,
            dims,
            density=density,
            grasp_fraction=0.4,
            n_points=64,
            n_dense=1024,
            rng=np.random.default_rng(0),
        )
    return _TOOLS[key]


def spec_for(tool: ToolGeometry, task: str, env: Environment = TABLE, **kw) -> EpisodeSpec:
    return EpisodeSpec(category=tool.category, task=task, environment=env, **kw)


def hand_rot(rec: EpisodeRecord, k: int) -> np.ndarray:
    return quat_to_matrix(rec.hand_pose[k, 3:])


def shear_force_g(rec: EpisodeRecord, k: int) -> np.ndarray:
    """Per-marker shear force on the gel in G, (2, 63, 3): traction along the pad's e1, e2."""
    tau = rec.traction[k]
    return tau[..., 0, None] * PAD_AXES[:, None, 0, :] + tau[..., 1, None] * PAD_AXES[:, None, 1, :]


def frames_between(rec: EpisodeRecord, t0: float, t1: float) -> np.ndarray:
    return np.nonzero((rec.t >= t0) & (rec.t <= t1))[0]


# ---------------------------------------------------------------------------------------------
# shared simulations
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def presses() -> dict[str, tuple[ToolGeometry, EpisodeRecord]]:
    """Static presses, settled: an upright symmetric scraper and a tilted, asymmetric crayon."""
    out = {}
    scraper = make_tool("scraper")
    spec = spec_for(scraper, "press", tilt=0.0, heading=0.0, press_depth=0.004, stroke_length=0.05, stroke_speed=0.05)
    out["scraper"] = (scraper, simulate_episode(scraper, spec))
    crayon = make_tool("crayon", tip_offset_ratio=0.4)
    spec = spec_for(
        crayon,
        "press",
        tilt=0.25,
        heading=0.3,
        press_depth=0.004,
        stroke_length=0.05,
        stroke_speed=0.05,
        grasp_rotation=(0.02, -0.03, 0.01),
    )
    out["crayon"] = (crayon, simulate_episode(crayon, spec))
    return out


@pytest.fixture(scope="module")
def sideways_crayon() -> tuple[ToolGeometry, EpisodeRecord, np.ndarray]:
    """A tilted crayon dragged along its own x (in the pad plane); returns the drag direction in W too."""
    tool = make_tool("crayon")
    heading = 0.4
    spec = spec_for(
        tool,
        "scrape",
        tilt=0.2,
        heading=heading,
        stroke_angle=-np.pi / 2,
        press_depth=0.003,
        stroke_length=0.04,
        stroke_speed=0.04,
    )
    d = np.array([np.cos(heading), np.sin(heading), 0.0])  # Rz(heading - pi/2) y = Rz(heading) x
    return tool, simulate_episode(tool, spec), d


@pytest.fixture(scope="module")
def sideways_scraper() -> tuple[ToolGeometry, EpisodeRecord]:
    """An upright scraper dragged sideways along +x (its blade's width): friction far below G twists it."""
    tool = make_tool("scraper")
    spec = spec_for(
        tool,
        "scrape",
        tilt=0.0,
        heading=0.0,
        stroke_angle=-np.pi / 2,
        press_depth=0.002,
        stroke_length=0.03,
        stroke_speed=0.03,
    )
    return tool, simulate_episode(tool, spec)


# ---------------------------------------------------------------------------------------------
# statics and consistency
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["scraper", "crayon"])
def test_static_press_contact_load_equals_grasp_load_plus_weight(presses, name):
    tool, rec = presses[name]
    for k in range(rec.n_frames - 5, rec.n_frames):
        s = rec.contacts_at(k)
        assert s.stop > s.start, "the settled press must be in contact"
        contact = rec.contact_force_world()[s].sum(axis=0)
        vertical_normal = float((rec.contact_normal_force[s] * rec.contact_normal[s, 2]).sum())
        grasp_world = hand_rot(rec, k) @ rec.wrench[k, :3]  # the tool pushes the hand up by this
        expected = grasp_world[2] + tool.mass * G
        assert grasp_world[2] > 3 * tool.mass * G, "the press must carry well more than the weight"
        assert vertical_normal == pytest.approx(expected, rel=0.02)
        # and the horizontal balance: friction carries what the grasp pushes sideways
        np.testing.assert_allclose(contact[:2], grasp_world[:2], atol=0.02 * abs(expected))


def test_static_press_moment_balance(presses):
    """About G's origin: contact moments + weight moment = the grasp moment the tool puts on the hand."""
    tool, rec = presses["crayon"]
    k = rec.n_frames - 1
    r_g = hand_rot(rec, k)
    p_g = rec.hand_pose[k, :3]
    s = rec.contacts_at(k)
    m_contact = np.cross(rec.contact_pos_world[s] - p_g, rec.contact_force_world()[s]).sum(axis=0)
    r_t = quat_to_matrix(rec.tool_pose[k, 3:])
    com = rec.tool_pose[k, :3] + r_t @ tool.com
    m_weight = np.cross(com - p_g, [0.0, 0.0, -tool.mass * G])
    m_grasp = r_g @ rec.wrench[k, 3:]
    scale = np.linalg.norm(rec.wrench[k, :3]) * 0.05  # force times a 5 cm lever
    np.testing.assert_allclose(m_contact + m_weight, m_grasp, atol=0.02 * scale)


def test_wrench_equals_pad_loads(presses, sideways_crayon, sideways_scraper):
    """The recorded wrench minus its damping share is what the pads' loads integrate to, per frame."""
    recs = [presses["scraper"][1], presses["crayon"][1], sideways_crayon[1], sideways_scraper[1]]
    for rec in recs:
        elastic = rec.pad.wrench_from_loads(rec.pressure, rec.traction)
        damping = rec.delta_dot @ rec.pad.damping_matrix().T
        scale = np.abs(rec.wrench).max()
        np.testing.assert_allclose(rec.wrench - damping, elastic, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(elastic, rec.delta @ rec.pad.stiffness().T, rtol=0, atol=1e-6 * scale)
        # pressure carries the grip preload: each pad's total is preload + the normal load share
        assert np.all(np.abs(rec.pressure.sum(axis=-1).mean(axis=-1) - rec.pad.preload) < 1e-6 * rec.pad.preload + 1e-9)


def test_vertical_press_loads_the_gel_along_the_tool_axis_symmetrically(presses):
    """Hand straight down, tool vertical and mirror-symmetric: the press pushes the tool up along its axis.

    The tool's axis (G z = each pad's e2) lies in the pad plane, so the table's reaction reaches the gel as
    uniform shear along e2 on both pads; there is no shear across (e1), no depth change (pressure stays
    at the preload), and every field is mirror-symmetric about the pad's centre column.
    """
    _, rec = presses["scraper"]
    k = rec.n_frames - 1
    tau, p = rec.traction[k], rec.pressure[k]
    along = tau[..., 1]
    assert along.mean() > 0, "the tool is pushed up into the hand: traction along +e2 (= +G z)"
    k_t, k_n = rec.pad.k_t, rec.pad.k_n
    shear_disp = np.abs(along).mean() / k_t
    depth_change = np.abs(p - rec.pad.preload / 63) / k_n
    assert depth_change.max() < 1e-3 * shear_disp
    assert np.abs(tau[..., 0]).max() < 1e-3 * np.abs(along).mean()
    assert along.std() < 1e-3 * along.mean()
    grid = lambda a: a.reshape(2, 7, 9)  # noqa: E731 - (pad, row, col)
    mirror = lambda a: grid(a)[:, :, ::-1]  # noqa: E731
    scale = np.abs(along).mean()
    np.testing.assert_allclose(grid(along), mirror(along), atol=1e-3 * scale)
    np.testing.assert_allclose(grid(tau[..., 0]), -mirror(tau[..., 0]), atol=1e-3 * scale)
    np.testing.assert_allclose(grid(p), mirror(p), atol=1e-3 * scale)


# ---------------------------------------------------------------------------------------------
# drags: friction makes the tool lag, and an offset friction twists it
# ---------------------------------------------------------------------------------------------


def test_drag_shear_opposes_the_drag(sideways_crayon):
    tool, rec, d = sideways_crayon
    frames = frames_between(rec, DRAG_START + 0.25, DRAG_START + 0.8)
    assert len(frames) >= 10
    forces = rec.contact_force_world()
    for k in frames:
        s = rec.contacts_at(k)
        assert s.stop > s.start
        shear_world = hand_rot(rec, k) @ shear_force_g(rec, k).sum(axis=(0, 1))
        friction_along = float(forces[s].sum(axis=0) @ d)
        assert friction_along < 0, "friction on the tool opposes the drag"
        assert shear_world @ d < 0, "the gel is sheared against the drag"
        assert shear_world @ d == pytest.approx(friction_along, rel=0.25)
        lag_world = hand_rot(rec, k) @ rec.delta[k, :3]
        assert lag_world @ d < 0, "the tool's grasp point lags behind the hand"


@pytest.mark.parametrize("which", ["crayon", "scraper"])
def test_offset_friction_twists_the_tool_in_the_pads(which, sideways_crayon, sideways_scraper):
    """Sideways friction far below G is a moment about the pads' normal (G y): the tool twists in the pads.

    Friction -F x_T at the working end (L below G) gives the tool +L F about G y; the pads take what the
    contact forces and the weight leave, so the grasp moment equals the contact + weight moment about G
    (quasi-static). For the crayon's point-like tip that is mostly the friction moment; the scraper's wide
    edge also shifts its normal load onto the trailing corner, which carries much of it. Either way
    M_y > 0, and each pad's shear, less its mean, is a rotation about the pad's normal: pad 1 (normal +y)
    counter-clockwise in its (e1, e2) axes, pad 0 (normal -y) clockwise.
    """
    tool, rec = (sideways_crayon[0], sideways_crayon[1]) if which == "crayon" else sideways_scraper
    frames = frames_between(rec, DRAG_START + 0.3, DRAG_START + 0.8)
    assert len(frames) >= 10
    a, b = marker_grid()[:, 0], marker_grid()[:, 1]
    rot = np.stack([-b, a], axis=-1)  # unit-rate rotation field about the pad normal
    forces = rec.contact_force_world()
    for k in frames:
        s = rec.contacts_at(k)
        assert s.stop > s.start
        r_g, p_g = hand_rot(rec, k), rec.hand_pose[k, :3]
        r_t = quat_to_matrix(rec.tool_pose[k, 3:])
        arm = rec.contact_pos_world[s] - p_g
        friction = forces[s] - rec.contact_normal_force[s, None] * rec.contact_normal[s]
        friction_moment = r_g.T @ np.cross(arm, friction).sum(axis=0)
        assert friction_moment[1] > 0
        m_y = rec.wrench[k, 4]
        assert m_y > 0, "the pads resist the friction moment"
        com = rec.tool_pose[k, :3] + r_t @ tool.com
        balance = r_g.T @ (np.cross(arm, forces[s]).sum(axis=0) + np.cross(com - p_g, [0.0, 0.0, -tool.mass * G]))
        np.testing.assert_allclose(balance, rec.wrench[k, 3:], atol=0.1 * m_y)
        if which == "crayon":
            assert friction_moment[1] > 0.5 * m_y
        coeff = []
        for pad in range(2):
            res = rec.traction[k, pad] - rec.traction[k, pad].mean(axis=0)
            c = float((res * rot).sum() / (rot * rot).sum())
            explained = c * c * (rot * rot).sum() / (res * res).sum()
            assert explained > 0.95
            coeff.append(c)
        assert coeff[1] > 0 > coeff[0]
        # the shear field's moment about G y is the wrench's M_y (the pressures act along y: no y moment)
        f = shear_force_g(rec, k)
        elastic_m_y = m_y - (rec.delta_dot[k] @ rec.pad.damping_matrix().T)[4]
        assert np.cross(rec.pad.marker_positions, f).sum(axis=(0, 1))[1] == pytest.approx(elastic_m_y, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# stability: the lightest crayon hangs in free air
# ---------------------------------------------------------------------------------------------


def _oscillation_energy(tool: ToolGeometry, spec: EpisodeSpec, rec: EpisodeRecord) -> np.ndarray:
    """Elastic + relative kinetic energy about the final equilibrium, per frame."""
    k_mat = rec.pad.stiffness()
    m_sp = spatial_inertia(tool, rest_grasp(tool, spec))
    dd = rec.delta - rec.delta[-1]
    return 0.5 * np.einsum("ni,ij,nj->n", dd, k_mat, dd) + 0.5 * np.einsum(
        "ni,ij,nj->n", rec.delta_dot, m_sp, rec.delta_dot
    )


LIGHT_HOLD = dict(
    task="hold",
    environment=TABLE,
    approach_height=0.05,
    duration=2.0,
    pad_stiffness=1500.0,
    pad_damping=2.5,
    normal_ratio=5.0,
)


@pytest.mark.parametrize("substeps", [1, 4])
def test_lightest_crayon_held_in_air_is_stable_with_implicit_coupling(substeps):
    tool = make_tool("crayon", "lo", density=1000.0)
    spec = EpisodeSpec(category="crayon", **LIGHT_HOLD)
    cfg = SceneConfig(substeps=substeps, settle_initial=False)  # released at delta = 0: it drops into the pads
    rec = simulate_episode(tool, spec, cfg)
    assert rec.n_frames == 61
    sag = tool.mass * G / rec.pad.stiffness()[2, 2]
    assert np.abs(rec.delta[:, :3]).max() < 3 * sag
    assert np.abs(rec.delta[:, 3:]).max() < 0.01
    assert rec.delta[-1, 2] == pytest.approx(-sag, rel=0.05)  # hangs at its weight over the axial stiffness
    energy = _oscillation_energy(tool, spec, rec)
    assert energy[-15:].max() < 1e-3 * energy[:15].max()
    assert np.all(np.diff(energy[5:]) <= 1e-12 + 0.05 * energy[5:-1])  # no growth once the drop is over


@pytest.mark.parametrize("substeps", [1, 4])
def test_explicit_pad_forces_blow_up_on_the_lightest_crayon(substeps):
    """Why the coupling is implicit: spin about the crayon's axis has w = sqrt(K/I) ~ 2e3 rad/s and a
    damping rate (c/k) w^2 ~ 8e3 /s; explicit forces need dt well below 1e-4 s (16 substeps still ring)."""
    tool = make_tool("crayon", "lo", density=1000.0)
    spec = EpisodeSpec(category="crayon", **LIGHT_HOLD)
    with pytest.raises(SimulationUnstable):
        simulate_episode(tool, spec, SceneConfig(substeps=substeps, coupling="explicit", settle_initial=False))


# ---------------------------------------------------------------------------------------------
# determinism, tasks and record layout
# ---------------------------------------------------------------------------------------------


def _all_arrays(rec: EpisodeRecord) -> dict[str, np.ndarray]:
    return {**rec.frame_arrays(), **rec.contact_arrays()}


def test_same_spec_gives_identical_arrays():
    tool = make_tool("crayon", tip_offset_ratio=0.3)
    cfg = SceneConfig()
    spec_a = draw_episode("crayon", tool, TABLE, np.random.default_rng(7), cfg)
    spec_b = draw_episode("crayon", tool, TABLE, np.random.default_rng(7), cfg)
    assert spec_a == spec_b
    spec = dataclasses.replace(spec_a, stroke_length=0.015, duration=0.0)
    a, b = _all_arrays(simulate_episode(tool, spec, cfg)), _all_arrays(simulate_episode(tool, spec, cfg))
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        assert a[name].tobytes() == b[name].tobytes(), name


@pytest.mark.parametrize("category", CATEGORIES)
@pytest.mark.parametrize("task", ["scrape", "draw", "peel"])
def test_every_task_makes_contact_in_its_contact_phase(category, task):
    assert task in TASKS
    tool = make_tool(category)
    env = CARROT if task == "peel" else TABLE
    cfg = SceneConfig()
    spec = draw_episode(category, tool, env, np.random.default_rng(3), cfg, task=task)
    spec = dataclasses.replace(spec, stroke_length=0.02, duration=0.0)  # short stroke: keep the test quick
    rec = simulate_episode(tool, spec, cfg)

    n = rec.n_frames
    duration = plan_trajectories(tool, spec)[1].duration
    assert n == int(np.floor(duration * cfg.record_hz + 1e-9)) + 1
    np.testing.assert_allclose(np.diff(rec.t), 1.0 / cfg.record_hz)
    shapes = {
        "tool_pose": (n, 7),
        "hand_pose": (n, 7),
        "target_pose": (n, 7),
        "delta": (n, 6),
        "delta_dot": (n, 6),
        "wrench": (n, 6),
        "pressure": (n, 2, 63),
        "traction": (n, 2, 63, 2),
        "slip_velocity": (n, 2, 63, 2),
        "phase": (n,),
    }
    for name, shape in shapes.items():
        assert getattr(rec, name).shape == shape, name
    assert rec.phase.dtype == np.int8 and rec.contact_offsets.dtype == np.int64

    counts = np.diff(rec.contact_offsets)
    assert rec.contact_offsets[0] == 0 and rec.contact_offsets[-1] == len(rec.contact_normal_force)
    assert set(np.unique(rec.phase)) == {0, 1, 2}
    assert np.all(np.diff(rec.phase) >= 0), "approach, then contact, then lift"
    assert counts[rec.phase == 0].sum() == 0 and counts[rec.phase == 2].sum() == 0
    in_phase = counts[rec.phase == 1]
    assert in_phase[0] > 0 and in_phase[-1] > 0 and (in_phase > 0).mean() > 0.5
    assert rec.contact_normal_force.max() > 0.05

    # manifold geometry: on the environment's surface, unit normals pointing out of it, poses consistent
    np.testing.assert_allclose(np.linalg.norm(rec.contact_normal, axis=1), 1.0, atol=1e-9)
    assert np.all(rec.contact_normal_force >= 0) and np.all(rec.contact_distance <= cfg.contact_distance)
    for j in range(len(rec.contact_env)):
        x, nrm = rec.contact_pos_world[j], rec.contact_normal[j]
        if rec.contact_env[j] == 0:
            assert abs(x[2] - env.table_z) < 5e-4 and nrm[2] > 0.99
        else:
            radial = x - env.cylinder_center
            radial[0] = 0.0
            assert abs(np.linalg.norm(radial) - env.cylinder_radius) < 5e-4
            assert radial @ nrm / np.linalg.norm(radial) > 0.99
    frame_of = np.repeat(np.arange(n), counts)
    r_t = quat_to_matrix(rec.tool_pose[frame_of, 3:])
    back = rec.tool_pose[frame_of, :3] + np.einsum("nij,nj->ni", r_t, rec.contact_pos_tool)
    np.testing.assert_allclose(back, rec.contact_pos_world, atol=1e-9)
    assert np.all((rec.contact_hull >= 0) & (rec.contact_hull < len(tool.hulls)))
    assert np.all(np.isfinite(rec.delta)) and np.abs(rec.delta[:, 3:]).max() < 1.0


def test_draw_episode_stays_in_the_paper_ranges():
    cfg = SceneConfig()
    for category in CATEGORIES:
        tool = make_tool(category)
        env = CARROT if category == "peeler" else TABLE
        for seed in range(10):
            spec = draw_episode(category, tool, env, np.random.default_rng(seed), cfg)
            assert 300 <= spec.kp_trans <= 800 and 20 <= spec.kp_rot <= 60
            assert 1400 <= spec.pad_stiffness <= 1500 and 1.5 <= spec.pad_damping <= 2.5
            assert spec.duration == pytest.approx(plan_trajectories(tool, spec)[1].duration)
            assert 2.0 < spec.duration < 8.0
            if category == "peeler":  # blade across the carrot, stroke along its axis, within its length
                assert abs(np.cos(spec.heading)) < np.sin(0.2)
                assert spec.stroke_length <= 1.6 * env.cylinder_half_length


def test_tool_weight_feed_forward_removes_the_hand_sag():
    tool = make_tool("scraper", "hi", density=2500.0)
    spec = spec_for(tool, "hold", approach_height=0.05, duration=0.5, kp_trans=300.0)
    sag = simulate_episode(tool, spec)
    held = simulate_episode(tool, spec, SceneConfig(compensate_tool_weight=True))
    drop = sag.target_pose[:, 2] - sag.hand_pose[:, 2]
    assert drop.min() == pytest.approx(tool.mass * G / spec.kp_trans, rel=0.05)
    assert np.abs(held.target_pose[:, :3] - held.hand_pose[:, :3]).max() < 1e-3 * drop.min()


# ---------------------------------------------------------------------------------------------
# a pure normal press: the contact load along the pads' normal
# ---------------------------------------------------------------------------------------------


def _mirror_error(field: np.ndarray, axis: int) -> float:
    """Largest |f - mirror(f)| of per-pad marker fields (2, 63), mirrored about the centre row (1) or column (2)."""
    grid = field.reshape(2, 7, 9)
    return float(np.abs(grid - np.flip(grid, axis=axis)).max())


@pytest.mark.parametrize("tilt", [np.pi / 2, -np.pi / 2], ids=["pad0-up", "pad1-up"])
def test_flat_press_along_the_pad_normal_changes_depth_only_symmetrically(tilt):
    """A scraper lying flat on its handle face, pads above and below it (G y vertical), pressed onto the table.

    tilt = +-pi/2 turns the tool's thin axis (T y = G y, the pads' normal) vertical with its long axis flat,
    and the grasp sits at the tool's centre of mass, so the weight has no moment about G: in air the tool
    only sags along G y, and on the table the flat handle face pins its rotation. The table's normal force
    thus reaches the gel purely along the pads' normal. Against the first (in-air) frame:
    (1) the depth change e - e_rest is uniform-signed and opposite on the pads: the tool is pushed toward
        the upper pad (compressing it) and away from the lower one, by the table force over the pads'
        total normal stiffness 2 * 63 * k_n (the frame-0 weight sag is undone in the same move);
    (2) the shear change |u - u_rest| is ~0: nothing loads the pad planes (measured <= 1.3e-3 of the depth);
    (3) the depth change is mirror-symmetric about the centre column (the scraper is mirror-symmetric in
        T x = G x = e1: no moment about G z) and about the centre row (no moment about G x: COM over G, a
        flat face on a flat table). A mirror error of 1% of the mean |de| (the tolerance) needs an in-hand
        roll about G z of ~3e-4 rad (columns span +-8 mm) or a pitch about G x of ~4e-4 rad (rows +-6 mm),
        ~10x what the contact solver leaves (measured <= 3e-5 rad, mirror errors <= 0.1%);
    (4) the manifold's normal forces carry the grasp wrench's G y component plus the weight.
    The hand and pads have no collision shapes, so the lower pad's overlap with the table is notional.
    """
    tool = make_tool("scraper")
    offset = float(tool.com[2] - tool.grasp_pose[2])  # grasp at the COM (mirror-symmetric tool: com x = y = 0)
    spec = spec_for(
        tool,
        "press",
        tilt=tilt,
        heading=0.0,
        grasp_offset=offset,
        press_depth=0.004,
        stroke_length=0.02,
        stroke_speed=0.04,
    )
    rec = simulate_episode(tool, spec)
    pad = rec.pad
    depth = rec.pressure / pad.k_n  # e = p / k_n, (T, 2, 63)
    shear = rec.traction / pad.k_t  # (u_x, u_y) = tau / k_t, (T, 2, 63, 2)
    assert rec.contacts_at(0).stop == rec.contacts_at(0).start, "frame 0 is the in-air rest"
    e_rest = pad.preload / 63 / pad.k_n
    for k in range(rec.n_frames - 5, rec.n_frames):
        s = rec.contacts_at(k)
        assert s.stop > s.start, "the settled press must be in contact"
        gy_up = hand_rot(rec, k)[2, 1]  # world z component of G's y axis
        assert abs(gy_up) > 0.999, "G y (the pads' normal) is vertical"
        upper, lower = (0, 1) if gy_up > 0 else (1, 0)  # pad 0 sits at +G y
        fn = float(rec.contact_normal_force[s].sum())
        assert np.all(rec.contact_normal[s, 2] > 0.999)

        de = depth[k] - depth[0]
        du = np.linalg.norm(shear[k] - shear[0], axis=-1)
        scale = float(np.abs(de).mean())
        # (1) opposite, clearly non-zero depth changes: table force over the pads' normal stiffness
        assert np.all(de[upper] > 0) and np.all(de[lower] < 0)
        assert scale > 0.2 * e_rest
        np.testing.assert_allclose(de[upper].mean(), fn / (2 * 63 * pad.k_n), rtol=0.02)
        np.testing.assert_allclose(de[lower].mean(), -de[upper].mean(), rtol=1e-6)
        # (2) no shear change
        assert du.max() < 0.05 * scale
        # (3) mirror symmetry about the centre column (x-symmetric tool) and the centre row (no pitch)
        assert _mirror_error(de, axis=2) < 0.01 * scale
        assert _mirror_error(de, axis=1) < 0.01 * scale
        # (4) normal forces = grasp wrench along G y (made vertical) + weight; the wrench is along G y only
        w = rec.wrench[k]
        assert fn == pytest.approx(w[1] * gy_up + tool.mass * G, rel=0.02)
        assert np.abs(w[[0, 2]]).max() < 0.02 * abs(w[1])
