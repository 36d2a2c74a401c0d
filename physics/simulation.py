"""The pybullet side of an episode (physics.scene has its types, drawing and conventions): the world of one
episode built in a DIRECT client, the stepping loop that couples hand and tool through the pads, and the
record assembled from the frames.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from physics.quiet import quiet_output

with quiet_output():  # pybullet prints its build time on import
    import pybullet as p
    from pybullet_utils import bullet_client

from physics.environment import Environment
from physics.pads import PadModel
from physics.scene import (
    EpisodeRecord,
    EpisodeSpec,
    SceneConfig,
    SimulationUnstable,
    expmap3,
    initial_sag,
    plan_trajectories,
    pose_matrix,
    rest_grasp,
    spatial_inertia,
)
from physics.tasks import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from physics.tools import ToolGeometry


def _principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    evals, evecs = np.linalg.eigh(np.asarray(inertia, dtype=np.float64))
    if np.linalg.det(evecs) < 0:
        evecs[:, 2] *= -1.0
    return evals, evecs


# ---------------------------------------------------------------------------------------------- pybullet world
@dataclass(frozen=True)
class _World:
    tool: int
    env_bodies: tuple[int, ...]  # table first, then the cylinder if present
    com_in_tool: np.ndarray  # 4x4 X_TC: the inertial (COM, principal axes) frame in the tool frame


def _build_world(
    c: bullet_client.BulletClient, tool: ToolGeometry, env: Environment, cfg: SceneConfig, tool_pose: np.ndarray
) -> _World:
    c.resetSimulation()
    c.setGravity(0.0, 0.0, -cfg.gravity)
    c.setPhysicsEngineParameter(
        fixedTimeStep=cfg.dt,
        numSubSteps=0,  # we step at the internal rate ourselves: the pad forces must be re-applied every step
        numSolverIterations=cfg.solver_iterations,
        deterministicOverlappingPairs=1,
    )
    body, com_in_tool = _add_tool(c, tool, cfg, tool_pose)
    return _World(body, _add_environment(c, env), com_in_tool)


def _add_tool(
    c: bullet_client.BulletClient, tool: ToolGeometry, cfg: SceneConfig, tool_pose: np.ndarray
) -> tuple[int, np.ndarray]:
    """The tool as a free multibody at tool_pose: its body id and X_TC, its inertial frame in the tool frame."""
    # createCollisionShapeArray takes no 'vertices', so a compound of convex hulls from memory is a multibody
    # with one fixed link per extra hull; the base carries the tool's full mass and principal inertia.
    shapes = [c.createCollisionShape(p.GEOM_MESH, vertices=h.vertices.tolist()) for h in tool.hulls]
    evals, evecs = _principal_axes(tool.inertia)
    com_in_tool = pose_matrix(np.asarray(tool.com, dtype=np.float64), evecs)
    n = len(shapes) - 1
    com = [float(x) for x in tool.com]
    body = c.createMultiBody(
        baseMass=tool.mass,
        baseCollisionShapeIndex=shapes[0],
        baseInertialFramePosition=com,
        baseInertialFrameOrientation=matrix_to_quat(evecs).tolist(),
        basePosition=tool_pose[:3, 3].tolist(),  # createMultiBody places the link (tool) frame
        baseOrientation=matrix_to_quat(tool_pose[:3, :3]).tolist(),
        linkMasses=[cfg.link_mass] * n,
        linkCollisionShapeIndices=shapes[1:],
        linkVisualShapeIndices=[-1] * n,
        linkPositions=[[0.0, 0.0, 0.0]] * n,  # relative to the parent's link frame: the tool frame
        linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkInertialFramePositions=[com] * n,  # keeps the composite COM at the tool's COM
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[p.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n,
    )
    c.changeDynamics(
        body,
        -1,
        localInertiaDiagonal=evals.tolist(),  # createMultiBody would use the hull's box inertia
        linearDamping=0.0,  # pybullet multibodies default to 0.04 velocity damping
        angularDamping=0.0,
        activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,  # a settled press must keep feeling the pads
    )
    for link in range(-1, n):
        c.changeDynamics(
            body,
            link,
            lateralFriction=cfg.friction,
            spinningFriction=cfg.spinning_friction,
            rollingFriction=cfg.rolling_friction,
            restitution=cfg.restitution,
            collisionMargin=cfg.collision_margin,
        )
    return body, com_in_tool


def _add_environment(c: bullet_client.BulletClient, env: Environment) -> tuple[int, ...]:
    """The table (and the cylinder, if the environment has one) as static bodies; the table first."""
    env_bodies = [
        c.createMultiBody(
            0.0,
            c.createCollisionShape(p.GEOM_BOX, halfExtents=[env.table_half_x, env.table_half_y, env.table_half_z]),
            basePosition=env.table_center.tolist(),
        )
    ]
    if env.has_cylinder:
        cyl = c.createCollisionShape(p.GEOM_CYLINDER, radius=env.cylinder_radius, height=2 * env.cylinder_half_length)
        s = math.sqrt(0.5)  # pybullet cylinders run along z: turn onto world x
        env_bodies.append(
            c.createMultiBody(0.0, cyl, basePosition=env.cylinder_center.tolist(), baseOrientation=[0.0, s, 0.0, s])
        )
    for e in env_bodies:  # pybullet multiplies friction and restitution of the pair: the tool's values decide
        c.changeDynamics(e, -1, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0, restitution=1.0)
    return tuple(env_bodies)


# ---------------------------------------------------------------------------------------------- the episode loop

_CLIENTS = threading.local()


def _client() -> bullet_client.BulletClient:
    """This thread's DIRECT client, connected once: connecting costs 3-7 ms, a few percent of an episode, and
    every episode starts with resetSimulation (_build_world), so reuse changes no byte (tests/physics/test_coupling.py).
    Keyed by pid as well: a forked worker must not share its parent's client."""
    c = getattr(_CLIENTS, "client", None)
    if c is None or _CLIENTS.pid != os.getpid():
        with quiet_output():  # and "argv[0]=" on every connect
            c = bullet_client.BulletClient(connection_mode=p.DIRECT)
        _CLIENTS.client, _CLIENTS.pid = c, os.getpid()
    return c


def simulate_episode(tool: ToolGeometry, spec: EpisodeSpec, cfg: SceneConfig | None = None) -> EpisodeRecord:
    """Run one episode in this thread's DIRECT pybullet client; deterministic for a given (tool, spec, cfg)."""
    return _simulate(_client(), tool, spec, cfg or SceneConfig())


@dataclass(frozen=True)
class _Setup:
    """An episode ready to step: its pad, targets, pybullet world, and the packed arrays of physics.coupling."""

    pad: PadModel
    k_mat: np.ndarray
    d_mat: np.ndarray
    tgt_p: np.ndarray  # hand targets at every internal step
    tgt_r: np.ndarray
    world: _World
    n_frames: int
    tg: np.ndarray
    mats: np.ndarray
    cst: np.ndarray
    st: np.ndarray  # the coupling's mutable state: hand pose and twist, the previous grasp wrench


def _setup(c: bullet_client.BulletClient, tool: ToolGeometry, spec: EpisodeSpec, cfg: SceneConfig) -> _Setup:
    """Targets, the start at static equilibrium, the pybullet world, and the coupling's constants."""
    from physics import (
        coupling,
    )  # numba: imported by the stages that step pybullet, not by every reader of scene's types

    pad = spec.pad_model(tool)
    k_mat, d_mat = pad.stiffness(), pad.damping_matrix()
    grasp = rest_grasp(tool, spec)
    _, hand_traj = plan_trajectories(tool, spec)
    duration = spec.duration if spec.duration > 0 else hand_traj.duration
    n_frames = int(math.floor(duration * cfg.record_hz + 1e-9)) + 1
    n_steps = (n_frames - 1) * cfg.steps_per_frame
    dt = cfg.dt
    # targets at every internal step (and at the frames), vectorized once
    tgt_p, tgt_v, tgt_r, tgt_w = hand_traj.evaluate(np.arange(n_steps + 1) * dt)

    # start at static equilibrium: hand sagging on its impedance under the tool's weight, tool sagging in the pads
    kp, kr = spec.kp_trans, spec.kp_rot
    kd = 2.0 * cfg.damping_ratio * math.sqrt(kp * cfg.hand_mass)
    kdr = 2.0 * cfg.damping_ratio * math.sqrt(kr * cfg.hand_inertia)
    # feed-forward of the tool's weight (world force, and its moment about G at the rest grasp)
    c_g = grasp[:3, :3].T @ (np.asarray(tool.com) - grasp[:3, 3])
    ff_force = np.array([0.0, 0.0, tool.mass * cfg.gravity if cfg.compensate_tool_weight else 0.0])
    r_h, p_h = tgt_r[0].copy(), tgt_p[0].copy()
    delta0 = np.zeros(6)
    for _ in range(3 if cfg.settle_initial else 0):
        delta0 = initial_sag(k_mat, c_g, tool.mass, r_h, cfg.gravity)
        w0 = k_mat @ delta0
        p_h = tgt_p[0] + (r_h @ w0[:3] + ff_force) / kp
        r_h = expmap3((r_h @ w0[3:] + np.cross(r_h @ c_g, ff_force)) / kr) @ tgt_r[0]
    x_wg = pose_matrix(p_h + r_h @ delta0[:3], r_h @ rotvec_to_matrix(delta0[3:]))
    x_wt = x_wg @ np.linalg.inv(grasp)
    world = _build_world(c, tool, spec.environment, cfg, x_wt)
    v_h, w_h = tgt_v[0].copy(), tgt_w[0].copy()

    # COM frame -> tool grasp frame, constant
    x_cg = np.linalg.inv(world.com_in_tool) @ grasp
    r_cg, p_cg = x_cg[:3, :3], x_cg[:3, 3]
    m_sp = spatial_inertia(tool, grasp)
    # backward Euler on the relative motion: solve (M + dt D + dt^2 K) nu' = M nu + dt (f_other - K delta)
    # for the end-of-step relative twist, with f_other (contacts, gravity, hand acceleration) estimated from
    # the previous step; the spring-damper then acts as -K delta - (D + dt K) nu'. At rest this is -K delta.
    implicit = cfg.coupling == "implicit"
    b_mat = d_mat + dt * k_mat
    a_inv = np.linalg.inv(m_sp + dt * b_mat)
    p_nu = a_inv @ m_sp
    q_mat = dt * a_inv
    m_over_dt = m_sp / dt
    # the per-step arithmetic is one compiled call (physics.coupling): numpy on 3- and 6-vectors cost four
    # times the pybullet step itself
    tg = coupling.pack_targets(tgt_p, tgt_v, tgt_r, tgt_w)
    mats = np.ascontiguousarray(np.stack([k_mat, d_mat, b_mat, p_nu, q_mat, m_over_dt]), dtype=np.float64)
    cst = coupling.pack_constants(
        p_cg, r_cg, c_g, ff_force, kp, kd, kr, kdr, 1.0 / cfg.hand_mass, 1.0 / cfg.hand_inertia, dt, implicit
    )
    # f_prev: grasp wrench on the tool in the previous step (G, about G's origin)
    st = coupling.pack_state(p_h, r_h, v_h, w_h, -(k_mat @ delta0), np.zeros(6))
    return _Setup(pad, k_mat, d_mat, tgt_p, tgt_r, world, n_frames, tg, mats, cst, st)


@dataclass(frozen=True)
class _Frames:
    """What the loop records at every frame: tool COM pose, hand pose, relative motion, contact manifold."""

    com: np.ndarray  # (F, 3)
    comq: np.ndarray  # (F, 4)
    hand_p: np.ndarray  # (F, 3)
    hand_r: np.ndarray  # (F, 3, 3)
    rel: np.ndarray  # (F, 12): delta, then its rate nu
    contacts: list[list[tuple]]


def _step_frames(c: bullet_client.BulletClient, s: _Setup, spec: EpisodeSpec, cfg: SceneConfig) -> _Frames:
    """The stepping loop: the pad force re-applied at every internal step, the state recorded at every frame."""
    from physics import coupling

    n_frames, spf, st = s.n_frames, cfg.steps_per_frame, s.st
    tg, mats, cst = s.tg, s.mats, s.cst
    rel = np.zeros(12)
    relative, substep = coupling.relative, coupling.substep
    # pybullet's functions with the client id passed positionally: bullet_client's partials merge a kwargs
    # dict on every call, which cost as much as the call
    get_pose, get_vel = p.getBasePositionAndOrientation, p.getBaseVelocity
    apply_f, apply_t, step = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
    cid, body, world_frame = c._client, s.world.tool, p.WORLD_FRAME

    rec_com = np.zeros((n_frames, 3))
    rec_comq = np.zeros((n_frames, 4))
    rec_hp = np.zeros((n_frames, 3))
    rec_hr = np.zeros((n_frames, 3, 3))
    rec_rel = np.zeros((n_frames, 12))
    contacts: list[list[tuple]] = []

    for frame in range(n_frames):
        pose = get_pose(body, cid)
        t_norm, r_norm = relative(pose, get_vel(body, cid), st, cst, rel)
        if not (t_norm <= cfg.max_delta_translation and r_norm <= cfg.max_delta_rotation):  # NaN fails too
            raise SimulationUnstable(
                f"{spec.category}/{spec.task}: in-hand displacement {rel[:6]} at t = {frame / cfg.record_hz:.3f} s "
                f"(coupling {cfg.coupling}, {cfg.substeps} substeps)"
            )
        rec_com[frame], rec_comq[frame] = pose
        rec_hp[frame], rec_hr[frame] = st[0:3], st[3:12].reshape(3, 3)
        rec_rel[frame] = rel
        contacts.append(_read_contacts(c, s.world, cfg.contact_distance))  # the manifold is only read per frame
        if frame == n_frames - 1:
            break
        for i in range(frame * spf, (frame + 1) * spf):
            pose = get_pose(body, cid)
            force, torque = substep(pose, get_vel(body, cid), i, st, tg, mats, cst, rel)
            apply_f(body, -1, force, pose[0], world_frame, cid)
            apply_t(body, -1, torque, world_frame, cid)
            step(cid)
    return _Frames(rec_com, rec_comq, rec_hp, rec_hr, rec_rel, contacts)


def _assemble(s: _Setup, f: _Frames, cfg: SceneConfig) -> EpisodeRecord:
    """The episode's record from the frames (vectorized): poses in W, elastic marker loads, contacts, phases."""
    n_frames, pad, k_mat, d_mat = s.n_frames, s.pad, s.k_mat, s.d_mat
    rec_delta, rec_nu = f.rel[:, :6].copy(), f.rel[:, 6:].copy()
    t = np.arange(n_frames) / cfg.record_hz
    r_c = quat_to_matrix(f.comq)
    x_ct = np.linalg.inv(s.world.com_in_tool)
    tool_p = f.com + np.einsum("nij,j->ni", r_c, x_ct[:3, 3])
    tool_r = r_c @ x_ct[:3, :3]
    frames_idx = np.arange(n_frames) * cfg.steps_per_frame
    pressure, traction = pad.marker_loads(rec_delta)
    offsets, carr = _pack_contacts(f.contacts, tool_p, tool_r)
    in_contact = np.diff(offsets) > 0
    return EpisodeRecord(
        t=t,
        tool_pose=np.concatenate([tool_p, matrix_to_quat(tool_r)], axis=1),
        hand_pose=np.concatenate([f.hand_p, matrix_to_quat(f.hand_r)], axis=1),
        target_pose=np.concatenate([s.tgt_p[frames_idx], matrix_to_quat(s.tgt_r[frames_idx])], axis=1),
        delta=rec_delta,
        delta_dot=rec_nu,
        wrench=rec_delta @ k_mat.T + rec_nu @ d_mat.T,
        pressure=pressure,
        traction=traction,
        slip_velocity=pad.slip_velocity(rec_nu),
        phase=_phases(in_contact),
        contact_offsets=offsets,
        pad=pad,
        **carr,
    )


def _simulate(c: bullet_client.BulletClient, tool: ToolGeometry, spec: EpisodeSpec, cfg: SceneConfig) -> EpisodeRecord:
    s = _setup(c, tool, spec, cfg)
    return _assemble(s, _step_frames(c, s, spec, cfg), cfg)


def _read_contacts(c: bullet_client.BulletClient, world: _World, max_distance: float) -> list[tuple]:
    """Manifold points of the last step between the tool (body A) and each environment body."""
    out = []
    get_contacts, cid = p.getContactPoints, c._client  # direct: bullet_client wraps every call in a new partial
    for env_index, e in enumerate(world.env_bodies):
        for cp in get_contacts(world.tool, e, physicsClientId=cid):
            if cp[8] <= max_distance:  # pybullet keeps speculative points up to its breaking threshold
                out.append((env_index, *cp[3:]))
    return out


def _pack_contacts(contacts: list[list[tuple]], tool_p: np.ndarray, tool_r: np.ndarray) -> tuple[np.ndarray, dict]:
    counts = np.array([len(f) for f in contacts], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    flat = [cp for f in contacts for cp in f]
    n = len(flat)
    # tuple layout after (env_index,): linkA, linkB, posA, posB, normalOnB, distance, normalForce,
    # friction1, dir1, friction2, dir2
    env = np.array([cp[0] for cp in flat], dtype=np.int8).reshape(n)
    hull = np.array([cp[1] + 1 for cp in flat], dtype=np.int16).reshape(n)  # link -1 (base) is hull 0
    pos_w = np.array([cp[3] for cp in flat], dtype=np.float64).reshape(n, 3)
    normal = np.array([cp[5] for cp in flat], dtype=np.float64).reshape(n, 3)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    dist = np.array([cp[6] for cp in flat], dtype=np.float64).reshape(n)
    fn = np.array([cp[7] for cp in flat], dtype=np.float64).reshape(n)
    fric = np.array([[cp[8], cp[10]] for cp in flat], dtype=np.float64).reshape(n, 2)
    fdir = np.array([[cp[9], cp[11]] for cp in flat], dtype=np.float64).reshape(n, 2, 3)
    frame_of = np.repeat(np.arange(len(contacts)), counts)
    pos_t = np.einsum("nji,nj->ni", tool_r[frame_of], pos_w - tool_p[frame_of])
    return offsets, {
        "contact_pos_tool": pos_t,
        "contact_pos_world": pos_w,
        "contact_normal": normal,
        "contact_normal_force": fn,
        "contact_friction": fric,
        "contact_friction_dir": fdir,
        "contact_distance": dist,
        "contact_hull": hull,
        "contact_env": env,
    }


def _phases(in_contact: np.ndarray) -> np.ndarray:
    """0 before the first contact frame, 2 after the last, 1 from the first to the last (gaps included)."""
    phase = np.zeros(len(in_contact), dtype=np.int8)
    if in_contact.any():
        first = int(np.argmax(in_contact))
        last = len(in_contact) - 1 - int(np.argmax(in_contact[::-1]))
        phase[first : last + 1] = 1
        phase[last + 1 :] = 2
    return phase


def bare_step_rate(
    tool: ToolGeometry,
    spec: EpisodeSpec,
    cfg: SceneConfig | None = None,
    steps: int = 2000,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Internal steps per second of bare pybullet stepping of the same scene (no pad forces, no recording).

    For the benchmark's ratio against simulate_episode; this is the only place that reads a clock (`clock`:
    time.process_time gives steps per CPU-second). Same client and the same direct call as _simulate.
    """
    cfg = cfg or SceneConfig()
    c = _client()
    _, hand_traj = plan_trajectories(tool, spec)
    tp, _, tr, _ = hand_traj.evaluate(np.zeros(1))
    x_wt = pose_matrix(tp[0], tr[0]) @ np.linalg.inv(rest_grasp(tool, spec))
    _build_world(c, tool, spec.environment, cfg, x_wt)
    step, cid = p.stepSimulation, c._client
    start = clock()
    for _ in range(steps):
        step(cid)
    return steps / (clock() - start)
