"""PyBullet scene: a tool held by two compliant pads in a virtual impedance-controlled hand (DESIGN 5.2).

The tool is a free pybullet multibody (its hulls as fixed links); the hand is a rigid body integrated here
in numpy, with no collision, driven by Cartesian impedance toward the scripted targets of physics.tasks.
Hand and tool are coupled only through the pad model (physics.pads): the same 6x6 stiffness K that the
sensor reads, so the grasp wrench and the marker loads agree by construction.

Conventions (SI; quaternions xyzw; poses are xyz + quaternion, 7 numbers):
- World W: z up, table top at environment.table_z. Tool frame T: physics.tools (z along the long axis,
  working end at z = 0). G: the gripper frame of physics.pads; hand_pose is the pose of G in W.
- Rest grasp X_TG: tool.grasp_pose moved by spec.grasp_offset along the tool z and turned by
  spec.grasp_rotation (a rotation vector in G). delta = (t, r): the tool's grasp frame X_WT X_TG relative
  to the hand, in G: t = R_G^T (p_toolgrasp - p_G), r = rotvec(R_G^T R_toolgrasp).
- delta_dot: the relative twist of the tool's grasp frame with respect to the hand, in G (t exact,
  r to first order in the angle).
- wrench: grasp wrench on the gripper in G about G's origin, K delta + D delta_dot. The tool receives the
  opposite (applied at its COM with the moment transferred from G's origin), the hand the wrench itself.
- pressure / traction: pad.marker_loads(delta), the ELASTIC loads only (the gel's deformation; a marker
  reads deformation, not viscous stress), so pad.wrench_from_loads(pressure, traction) = wrench -
  D delta_dot = K delta exactly. Rate effects are the sensor's business (physics 5.3 'hysteresis').
- Contact manifolds come from getContactPoints(tool, environment body) with the tool as body A:
  contact_normal is pybullet's contactNormalOnB, which points from the environment onto the tool, and the
  force of contact j on the tool is normal_force_j normal_j + sum_k friction_jk friction_dir_jk. Frame k
  holds the manifold of the last internal step before t_k; points farther than cfg.contact_distance
  (pybullet keeps speculative ones) are dropped. phase: 0 before the first frame with a contact, 2 after
  the last, 1 in between (a crayon's hop between strokes stays 1).
- Coupling: pybullet steps at physics_hz * substeps and the pad force is re-applied every step. Explicit
  spring-damper forces blow up on light tools (a crayon spinning about its axis: sqrt(K/I) ~ 2e3 rad/s,
  damping rate (c/k) K/I ~ 8e3 /s), so by default the force is backward Euler on the tool's relative
  motion (see _simulate). It equals -(K delta + D delta_dot) at rest and differs by O(dt) while moving;
  the recorded wrench is always the model's K delta + D delta_dot.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from physics.quiet import quiet_output

with quiet_output():  # pybullet prints its build time on import
    import pybullet as p
    from pybullet_utils import bullet_client

from physics.environment import Environment
from physics.pads import PadModel, skew
from physics.tasks import (
    DEFAULT_TASK,
    TASKS,
    Trajectory,
    hand_trajectory,
    matrix_to_quat,
    quat_to_matrix,
    rotvec_to_matrix,
    tool_trajectory,
)
from physics.tools import ToolGeometry


class SimulationUnstable(RuntimeError):
    """The in-hand displacement left the pad model's range (or went non-finite): the episode is invalid."""


# ---------------------------------------------------------------------------------------------
# configuration and per-episode spec
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeRanges:
    """Uniform ranges (lo, hi) that draw_episode samples; fixed draw order (see draw_episode)."""

    kp_trans: tuple[float, float] = (300.0, 800.0)  # N/m, the seed's kp_min/kp_max
    kp_rot: tuple[float, float] = (20.0, 60.0)  # N m/rad
    pad_stiffness: tuple[float, float] = (1400.0, 1500.0)  # N/m overall tangential (TacSL)
    pad_damping: tuple[float, float] = (1.5, 2.5)  # N s/m overall (TacSL)
    normal_ratio: tuple[float, float] = (3.0, 5.0)  # k_n / k_t per marker (a thin, nearly incompressible gel)
    preload: tuple[float, float] = (2.0, 5.0)  # N per pad: ~0.5-2.5 mm of gel indentation
    grasp_offset: tuple[float, float] = (-0.005, 0.005)  # m along the tool axis
    grasp_rotation: tuple[float, float] = (-0.05, 0.05)  # rad, per rotation-vector component
    centre_xy: tuple[float, float] = (-0.05, 0.05)  # m, stroke centre on the table
    heading: tuple[float, float] = (-math.pi, math.pi)
    peel_heading_jitter: tuple[float, float] = (-0.15, 0.15)  # rad off "blade across the carrot"
    # blade tasks push the edge forward with the handle trailing; below atan(friction) from vertical the
    # friction torque turns the tool upright and digs the edge in (a self-locking wedge), so lean more
    tilt_scrape: tuple[float, float] = (0.6, 0.9)
    tilt_draw: tuple[float, float] = (0.15, 0.45)
    tilt_peel: tuple[float, float] = (0.6, 0.9)
    press_depth: tuple[float, float] = (0.002, 0.006)  # m commanded below touching
    stroke_scrape: tuple[float, float] = (0.04, 0.08)
    stroke_draw: tuple[float, float] = (0.02, 0.04)  # each arm of the cross
    stroke_peel: tuple[float, float] = (0.04, 0.07)
    stroke_speed: tuple[float, float] = (0.03, 0.06)  # m/s
    approach_height: tuple[float, float] = (0.015, 0.03)
    lift_height: tuple[float, float] = (0.02, 0.04)


@dataclass(frozen=True)
class SceneConfig:
    """Scene physics. The simulation steps at physics_hz * substeps and applies the pad forces every step."""

    physics_hz: float = 240.0
    record_hz: float = 30.0
    substeps: int = 4  # the seed's; 960 Hz internal steps
    gravity: float = 9.81
    friction: float = 0.5  # tool-environment Coulomb coefficient (the environment's own is 1: pybullet multiplies)
    spinning_friction: float = 1e-4  # m (torsional friction arm)
    rolling_friction: float = 1e-5  # m
    restitution: float = 0.0
    solver_iterations: int = 50
    collision_margin: float = 1e-4  # m; pybullet's default 1 mm inflates convex hulls and lifts the tool 1 mm
    link_mass: float = 1e-6  # kg of each extra hull link (the base carries the tool's mass and inertia)
    hand_mass: float = 1.0  # kg of the virtual hand (its own weight is compensated by the controller)
    hand_inertia: float = 0.01  # kg m^2, isotropic
    compensate_tool_weight: bool = False  # True: the controller also feeds forward the tool's static weight
    damping_ratio: float = 1.0  # impedance: kd = 2 zeta sqrt(kp m)
    coupling: str = "implicit"  # 'implicit' (backward Euler on the pad spring) or 'explicit'
    contact_distance: float = 1e-4  # m: a manifold point is a contact when its distance is at most this
    settle_initial: bool = True  # start at the static sag under the tool's weight (False: delta = 0, a drop)
    max_delta_translation: float = 0.02  # m; beyond it the stick model is meaningless -> SimulationUnstable
    max_delta_rotation: float = 1.0  # rad
    ranges: EpisodeRanges = field(default_factory=EpisodeRanges)

    def __post_init__(self) -> None:
        ratio = self.physics_hz * self.substeps / self.record_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"physics_hz * substeps / record_hz must be a whole number, got {ratio}")
        if self.coupling not in ("implicit", "explicit"):
            raise ValueError(f"coupling must be 'implicit' or 'explicit', got {self.coupling!r}")

    @property
    def dt(self) -> float:
        """Internal step (s)."""
        return 1.0 / (self.physics_hz * self.substeps)

    @property
    def steps_per_frame(self) -> int:
        return int(round(self.physics_hz * self.substeps / self.record_hz))


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything one episode needs besides the tool; vectors are tuples so the spec is hashable."""

    category: str
    task: str
    environment: Environment
    kp_trans: float = 500.0  # N/m
    kp_rot: float = 40.0  # N m/rad
    pad_stiffness: float = 1450.0  # N/m overall tangential
    pad_damping: float = 2.0  # N s/m overall
    normal_ratio: float = 4.0
    preload: float = 3.0  # N per pad
    grasp_offset: float = 0.0  # m along the tool axis
    grasp_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rotation vector in G
    centre_xy: tuple[float, float] = (0.0, 0.0)  # m, world
    heading: float = 0.0  # rad about world z
    tilt: float = 0.0  # rad about the tool's x
    stroke_angle: float = 0.0  # rad: stroke direction Rz(heading + stroke_angle) y
    stroke_length: float = 0.05  # m
    stroke_speed: float = 0.04  # m/s
    press_depth: float = 0.003  # m below touching
    approach_height: float = 0.02  # m
    lift_height: float = 0.03  # m
    duration: float = 0.0  # s; 0 means the trajectory's own length

    def pad_model(self, tool: ToolGeometry) -> PadModel:
        return PadModel.from_overall(
            self.pad_stiffness, self.pad_damping, self.normal_ratio, self.preload, tool.grasp_half_gap
        )


@dataclass(frozen=True, eq=False)  # arrays: compare field by field, not with ==
class EpisodeRecord:
    """What simulate_episode recorded; per-frame arrays lead with T, contact arrays with C (ragged by offsets)."""

    t: np.ndarray  # (T,)
    tool_pose: np.ndarray  # (T, 7) tool frame origin in W
    hand_pose: np.ndarray  # (T, 7) G in W
    target_pose: np.ndarray  # (T, 7) commanded G in W
    delta: np.ndarray  # (T, 6)
    delta_dot: np.ndarray  # (T, 6)
    wrench: np.ndarray  # (T, 6) K delta + D delta_dot, on the gripper, in G
    pressure: np.ndarray  # (T, 2, 63) elastic, preload included
    traction: np.ndarray  # (T, 2, 63, 2) elastic
    slip_velocity: np.ndarray  # (T, 2, 63, 2)
    phase: np.ndarray  # (T,) int8: 0 approach, 1 contact, 2 lift
    contact_offsets: np.ndarray  # (T+1,) int64
    contact_pos_tool: np.ndarray  # (C, 3) on the tool's surface, tool frame
    contact_pos_world: np.ndarray  # (C, 3) the same point in W
    contact_normal: np.ndarray  # (C, 3) unit, from the environment onto the tool
    contact_normal_force: np.ndarray  # (C,) N, >= 0
    contact_friction: np.ndarray  # (C, 2) N along contact_friction_dir
    contact_friction_dir: np.ndarray  # (C, 2, 3)
    contact_distance: np.ndarray  # (C,) m, negative when penetrating
    contact_hull: np.ndarray  # (C,) int16 index into tool.hulls
    contact_env: np.ndarray  # (C,) int8: 0 table, 1 cylinder
    pad: PadModel

    FRAME_FIELDS = (
        "t", "tool_pose", "hand_pose", "target_pose", "delta", "delta_dot", "wrench",
        "pressure", "traction", "slip_velocity", "phase",
    )  # fmt: skip
    CONTACT_FIELDS = (
        "contact_pos_tool", "contact_pos_world", "contact_normal", "contact_normal_force",
        "contact_friction", "contact_friction_dir", "contact_distance", "contact_hull", "contact_env",
    )  # fmt: skip

    @property
    def n_frames(self) -> int:
        return len(self.t)

    def frame_arrays(self) -> dict[str, np.ndarray]:
        """Per-frame arrays (leading dimension T), in a fixed order."""
        return {name: getattr(self, name) for name in self.FRAME_FIELDS}

    def contact_arrays(self) -> dict[str, np.ndarray]:
        """Ragged contact arrays (leading dimension C) plus contact_offsets (T+1)."""
        out = {"contact_offsets": self.contact_offsets}
        out.update({name: getattr(self, name) for name in self.CONTACT_FIELDS})
        return out

    def contacts_at(self, frame: int) -> slice:
        return slice(int(self.contact_offsets[frame]), int(self.contact_offsets[frame + 1]))

    def contact_force_world(self) -> np.ndarray:
        """(C, 3) total contact force on the tool per manifold point: normal plus both friction terms."""
        return self.contact_normal_force[:, None] * self.contact_normal + np.einsum(
            "ck,ckx->cx", self.contact_friction, self.contact_friction_dir
        )


# ---------------------------------------------------------------------------------------------
# drawing an episode
# ---------------------------------------------------------------------------------------------


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def draw_episode(
    category: str,
    tool: ToolGeometry,
    environment: Environment,
    rng: np.random.Generator,
    cfg: SceneConfig,
    task: str | None = None,
) -> EpisodeSpec:
    """All per-episode randomization, from rng only, in a fixed order (same rng state -> same spec)."""
    r = cfg.ranges
    task = task or DEFAULT_TASK[category]
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    kp_trans, kp_rot = _u(rng, r.kp_trans), _u(rng, r.kp_rot)
    stiffness, damping = _u(rng, r.pad_stiffness), _u(rng, r.pad_damping)
    ratio, preload = _u(rng, r.normal_ratio), _u(rng, r.preload)
    offset = _u(rng, r.grasp_offset)
    rot = tuple(float(x) for x in rng.uniform(r.grasp_rotation[0], r.grasp_rotation[1], size=3))
    centre = (_u(rng, r.centre_xy), _u(rng, r.centre_xy))
    heading = _u(rng, r.heading)
    jitter = _u(rng, r.peel_heading_jitter)
    depth, speed = _u(rng, r.press_depth), _u(rng, r.stroke_speed)
    approach, lift = _u(rng, r.approach_height), _u(rng, r.lift_height)
    tilt = {"scrape": r.tilt_scrape, "draw": r.tilt_draw, "peel": r.tilt_peel}.get(task, (0.0, 0.0))
    tilt_v = _u(rng, tilt)
    stroke = {"scrape": r.stroke_scrape, "draw": r.stroke_draw, "peel": r.stroke_peel}.get(task, (0.02, 0.02))
    length = _u(rng, stroke)
    if task == "peel" and environment.has_cylinder:
        # blade across the carrot (tool x along world y), stroke along the carrot's axis, on its top
        heading = math.pi / 2 + jitter
        centre = (environment.cylinder_x, environment.cylinder_y)
        length = min(length, 1.6 * environment.cylinder_half_length)
    # a crayon is pulled like a pen, tip trailing (the first arm of the cross runs against the lean)
    stroke_angle = math.pi if task == "draw" else 0.0
    spec = EpisodeSpec(
        category=category,
        task=task,
        environment=environment,
        kp_trans=kp_trans,
        kp_rot=kp_rot,
        pad_stiffness=stiffness,
        pad_damping=damping,
        normal_ratio=ratio,
        preload=preload,
        grasp_offset=offset,
        grasp_rotation=rot,  # type: ignore[arg-type]
        centre_xy=centre,
        heading=heading,
        tilt=tilt_v,
        stroke_angle=stroke_angle,
        stroke_length=length,
        stroke_speed=speed,
        press_depth=depth,
        approach_height=approach,
        lift_height=lift,
    )
    return _with_duration(spec, tool)


def _with_duration(spec: EpisodeSpec, tool: ToolGeometry) -> EpisodeSpec:
    return dataclasses.replace(spec, duration=plan_trajectories(tool, spec)[1].duration)


# ---------------------------------------------------------------------------------------------
# geometry helpers
# ---------------------------------------------------------------------------------------------


def _pose_matrix(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, position
    return m


def rest_grasp(tool: ToolGeometry, spec: EpisodeSpec) -> np.ndarray:
    """X_TG (4x4): where G sits on the tool at rest, after the episode's grasp offset and rotation."""
    g = np.asarray(tool.grasp_pose, dtype=np.float64)
    pos = g[:3] + np.array([0.0, 0.0, spec.grasp_offset])
    rot = quat_to_matrix(g[3:]) @ rotvec_to_matrix(np.asarray(spec.grasp_rotation, dtype=np.float64))
    return _pose_matrix(pos, rot)


def contact_surface(spec: EpisodeSpec) -> float:
    """Height of the surface the task works on: the carrot's top for peeling on a cylinder, else the table."""
    env = spec.environment
    if spec.task == "peel" and env.has_cylinder:
        return env.table_z + 2.0 * env.cylinder_radius
    return env.table_z


def plan_trajectories(tool: ToolGeometry, spec: EpisodeSpec) -> tuple[Trajectory, Trajectory]:
    """(nominal tool trajectory, commanded hand trajectory) for the episode."""
    verts = np.concatenate([h.vertices for h in tool.hulls])
    tool_traj = tool_trajectory(
        spec.task,
        verts,
        contact_surface(spec),
        np.asarray(spec.centre_xy, dtype=np.float64),
        spec.heading,
        spec.tilt,
        spec.stroke_angle,
        spec.stroke_length,
        spec.stroke_speed,
        spec.press_depth,
        spec.approach_height,
        spec.lift_height,
    )
    return tool_traj, hand_trajectory(tool_traj, rest_grasp(tool, spec))


def spatial_inertia(tool: ToolGeometry, grasp: np.ndarray) -> np.ndarray:
    """6x6 spatial inertia of the tool about the rest grasp frame's origin, in its axes ((force, torque) order)."""
    r = grasp[:3, :3]
    c = r.T @ (np.asarray(tool.com) - grasp[:3, 3])
    ic = r.T @ np.asarray(tool.inertia) @ r
    s = skew(c)
    m = tool.mass
    return np.block([[m * np.eye(3), -m * s], [m * s, ic - m * s @ s]])


def _principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    evals, evecs = np.linalg.eigh(np.asarray(inertia, dtype=np.float64))
    if np.linalg.det(evecs) < 0:
        evecs[:, 2] *= -1.0
    return evals, evecs


# ---------------------------------------------------------------------------------------------
# pybullet world
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _World:
    tool: int
    env_bodies: tuple[int, ...]  # table first, then the cylinder if present
    com_in_tool: np.ndarray  # 4x4 X_TC: the inertial (COM, principal axes) frame in the tool frame


def _build_world(c: bullet_client.BulletClient, tool: ToolGeometry, env: Environment, cfg: SceneConfig,
                 tool_pose: np.ndarray) -> _World:  # fmt: skip
    c.resetSimulation()
    c.setGravity(0.0, 0.0, -cfg.gravity)
    c.setPhysicsEngineParameter(
        fixedTimeStep=cfg.dt,
        numSubSteps=0,  # we step at the internal rate ourselves: the pad forces must be re-applied every step
        numSolverIterations=cfg.solver_iterations,
        deterministicOverlappingPairs=1,
    )
    # createCollisionShapeArray takes no 'vertices', so a compound of convex hulls from memory is a multibody
    # with one fixed link per extra hull; the base carries the tool's full mass and principal inertia.
    shapes = [c.createCollisionShape(p.GEOM_MESH, vertices=h.vertices.tolist()) for h in tool.hulls]
    evals, evecs = _principal_axes(tool.inertia)
    com_in_tool = _pose_matrix(np.asarray(tool.com, dtype=np.float64), evecs)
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
    env_bodies = [c.createMultiBody(0.0, c.createCollisionShape(
        p.GEOM_BOX, halfExtents=[env.table_half_x, env.table_half_y, env.table_half_z]),
        basePosition=env.table_center.tolist())]  # fmt: skip
    if env.has_cylinder:
        cyl = c.createCollisionShape(p.GEOM_CYLINDER, radius=env.cylinder_radius, height=2 * env.cylinder_half_length)
        s = math.sqrt(0.5)  # pybullet cylinders run along z: turn onto world x
        env_bodies.append(c.createMultiBody(0.0, cyl, basePosition=env.cylinder_center.tolist(),
                                            baseOrientation=[0.0, s, 0.0, s]))  # fmt: skip
    for e in env_bodies:  # pybullet multiplies friction and restitution of the pair: the tool's values decide
        c.changeDynamics(e, -1, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0, restitution=1.0)
    return _World(body, tuple(env_bodies), com_in_tool)


# ---------------------------------------------------------------------------------------------
# the episode loop
# ---------------------------------------------------------------------------------------------


def _expmap3(w: np.ndarray) -> np.ndarray:
    """Rodrigues for one rotation vector (the initial sag; physics.coupling has the per-step one)."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < 1e-12:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    s, c1 = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    return np.array(
        [
            [1.0 - c1 * (y * y + z * z), c1 * x * y - s * z, c1 * x * z + s * y],
            [c1 * x * y + s * z, 1.0 - c1 * (x * x + z * z), c1 * y * z - s * x],
            [c1 * x * z - s * y, c1 * y * z + s * x, 1.0 - c1 * (x * x + y * y)],
        ]
    )


def _initial_sag(k: np.ndarray, c_g: np.ndarray, mass: float, r_hand: np.ndarray, g: float) -> np.ndarray:
    """delta that holds the tool's weight at rest (COM at c_g in G), so episodes start without a drop."""
    weight = r_hand.T @ np.array([0.0, 0.0, -mass * g])
    w = np.concatenate([weight, np.cross(c_g, weight)])  # the weight's wrench on the gripper, about G
    return np.linalg.solve(k, w)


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


def _simulate(c: bullet_client.BulletClient, tool: ToolGeometry, spec: EpisodeSpec, cfg: SceneConfig) -> EpisodeRecord:
    from physics import coupling  # numba: imported by the stages that step pybullet, not by every reader of scene's types

    pad = spec.pad_model(tool)
    k_mat, d_mat = pad.stiffness(), pad.damping_matrix()
    grasp = rest_grasp(tool, spec)
    _, hand_traj = plan_trajectories(tool, spec)
    duration = spec.duration if spec.duration > 0 else hand_traj.duration
    spf = cfg.steps_per_frame
    n_frames = int(math.floor(duration * cfg.record_hz + 1e-9)) + 1
    n_steps = (n_frames - 1) * spf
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
        delta0 = _initial_sag(k_mat, c_g, tool.mass, r_h, cfg.gravity)
        w0 = k_mat @ delta0
        p_h = tgt_p[0] + (r_h @ w0[:3] + ff_force) / kp
        r_h = _expmap3((r_h @ w0[3:] + np.cross(r_h @ c_g, ff_force)) / kr) @ tgt_r[0]
    x_wg = _pose_matrix(p_h + r_h @ delta0[:3], r_h @ rotvec_to_matrix(delta0[3:]))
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

    # pybullet's functions with the client id passed positionally: bullet_client's partials merge a kwargs
    # dict on every call, which cost as much as the call
    get_pose, get_vel = p.getBasePositionAndOrientation, p.getBaseVelocity
    apply_f, apply_t, step = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
    cid, body, world_frame = c._client, world.tool, p.WORLD_FRAME
    # the per-step arithmetic is one compiled call (physics.coupling): numpy on 3- and 6-vectors cost four
    # times the pybullet step itself
    tg = coupling.pack_targets(tgt_p, tgt_v, tgt_r, tgt_w)
    mats = np.ascontiguousarray(np.stack([k_mat, d_mat, b_mat, p_nu, q_mat, m_over_dt]), dtype=np.float64)
    cst = coupling.pack_constants(p_cg, r_cg, c_g, ff_force, kp, kd, kr, kdr, 1.0 / cfg.hand_mass,
                                  1.0 / cfg.hand_inertia, dt, implicit)
    # f_prev: grasp wrench on the tool in the previous step (G, about G's origin)
    st = coupling.pack_state(p_h, r_h, v_h, w_h, -(k_mat @ delta0), np.zeros(6))
    rel = np.zeros(12)
    relative, substep = coupling.relative, coupling.substep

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
        contacts.append(_read_contacts(c, world, cfg.contact_distance))  # the manifold is only read per frame
        if frame == n_frames - 1:
            break
        for i in range(frame * spf, (frame + 1) * spf):
            pose = get_pose(body, cid)
            force, torque = substep(pose, get_vel(body, cid), i, st, tg, mats, cst, rel)
            apply_f(body, -1, force, pose[0], world_frame, cid)
            apply_t(body, -1, torque, world_frame, cid)
            step(cid)
    rec_delta, rec_nu = rec_rel[:, :6].copy(), rec_rel[:, 6:].copy()

    # ---- assemble the record (vectorized) ----
    t = np.arange(n_frames) / cfg.record_hz
    r_c = quat_to_matrix(rec_comq)
    x_ct = np.linalg.inv(world.com_in_tool)
    tool_p = rec_com + np.einsum("nij,j->ni", r_c, x_ct[:3, 3])
    tool_r = r_c @ x_ct[:3, :3]
    frames_idx = np.arange(n_frames) * spf
    pressure, traction = pad.marker_loads(rec_delta)
    offsets, carr = _pack_contacts(contacts, tool_p, tool_r)
    in_contact = np.diff(offsets) > 0
    return EpisodeRecord(
        t=t,
        tool_pose=np.concatenate([tool_p, matrix_to_quat(tool_r)], axis=1),
        hand_pose=np.concatenate([rec_hp, matrix_to_quat(rec_hr)], axis=1),
        target_pose=np.concatenate([tgt_p[frames_idx], matrix_to_quat(tgt_r[frames_idx])], axis=1),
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


def bare_step_rate(tool: ToolGeometry, spec: EpisodeSpec, cfg: SceneConfig | None = None, steps: int = 2000,
                   clock: Callable[[], float] = time.perf_counter) -> float:
    """Internal steps per second of bare pybullet stepping of the same scene (no pad forces, no recording).

    For the benchmark's ratio against simulate_episode; this is the only place that reads a clock (`clock`:
    time.process_time gives steps per CPU-second). Same client and the same direct call as _simulate.
    """
    cfg = cfg or SceneConfig()
    c = _client()
    _, hand_traj = plan_trajectories(tool, spec)
    tp, _, tr, _ = hand_traj.evaluate(np.zeros(1))
    x_wt = _pose_matrix(tp[0], tr[0]) @ np.linalg.inv(rest_grasp(tool, spec))
    _build_world(c, tool, spec.environment, cfg, x_wt)
    step, cid = p.stepSimulation, c._client
    start = clock()
    for _ in range(steps):
        step(cid)
    return steps / (clock() - start)
