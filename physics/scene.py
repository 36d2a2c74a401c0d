"""The scene: a tool held by two compliant pads in a virtual impedance-controlled hand (docs/design.md 5.2): its
config, episode specs and records, the drawing of episodes, and the kinematics; physics.simulation steps it in
pybullet.

The tool is a free pybullet multibody (its hulls as fixed links); the hand is a rigid body integrated in
numpy (physics.simulation, physics.coupling), with no collision, driven by Cartesian impedance toward the
scripted targets of physics.tasks.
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
  motion (physics.simulation). It equals -(K delta + D delta_dot) at rest and differs by O(dt) while moving;
  the recorded wrench is always the model's K delta + D delta_dot.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from physics.environment import Environment
from physics.pads import PadModel, skew
from physics.tasks import (
    DEFAULT_TASK,
    TASKS,
    Trajectory,
    hand_trajectory,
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

    kp_trans: tuple[float, float] = (300.0, 800.0)  # N/m, the paper's kp_min/kp_max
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


def middle_pad(ranges: EpisodeRanges, half_gap: float) -> PadModel:
    """The pads at the middle of a scene's ranges: the model's own (the simulator draws around them), and a world's
    while it holds the calibration block."""
    mid = {
        name: float(np.mean(getattr(ranges, name)))
        for name in ("pad_stiffness", "pad_damping", "normal_ratio", "preload")
    }
    return PadModel.from_overall(
        mid["pad_stiffness"], mid["pad_damping"], mid["normal_ratio"], mid["preload"], half_gap
    )


@dataclass(frozen=True)
class SceneConfig:
    """Scene physics. The simulation steps at physics_hz * substeps and applies the pad forces every step."""

    physics_hz: float = 240.0
    record_hz: float = 30.0
    substeps: int = 4  # the paper's; 960 Hz internal steps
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
    hover_height: float = 0.0  # m; > 0: the stroke glides at this clearance before and after its press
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
        "t",
        "tool_pose",
        "hand_pose",
        "target_pose",
        "delta",
        "delta_dot",
        "wrench",
        "pressure",
        "traction",
        "slip_velocity",
        "phase",
    )
    CONTACT_FIELDS = (
        "contact_pos_tool",
        "contact_pos_world",
        "contact_normal",
        "contact_normal_force",
        "contact_friction",
        "contact_friction_dir",
        "contact_distance",
        "contact_hull",
        "contact_env",
    )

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
        grasp_rotation=rot,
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


def with_hover(spec: EpisodeSpec, tool: ToolGeometry, hover_height: float) -> EpisodeSpec:
    """The episode with a stroke that hovers at `hover_height` before and after its press (physics.tasks)."""
    return _with_duration(dataclasses.replace(spec, hover_height=hover_height), tool)


# ---------------------------------------------------------------------------------------------
# geometry helpers
# ---------------------------------------------------------------------------------------------


def pose_matrix(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, position
    return m


def rest_grasp(tool: ToolGeometry, spec: EpisodeSpec) -> np.ndarray:
    """X_TG (4x4): where G sits on the tool at rest, after the episode's grasp offset and rotation."""
    g = np.asarray(tool.grasp_pose, dtype=np.float64)
    pos = g[:3] + np.array([0.0, 0.0, spec.grasp_offset])
    rot = quat_to_matrix(g[3:]) @ rotvec_to_matrix(np.asarray(spec.grasp_rotation, dtype=np.float64))
    return pose_matrix(pos, rot)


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
        spec.hover_height,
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


def expmap3(w: np.ndarray) -> np.ndarray:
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


def initial_sag(k: np.ndarray, c_g: np.ndarray, mass: float, r_hand: np.ndarray, g: float) -> np.ndarray:
    """delta that holds the tool's weight at rest (COM at c_g in G), so episodes start without a drop."""
    weight = r_hand.T @ np.array([0.0, 0.0, -mass * g])
    w = np.concatenate([weight, np.cross(c_g, weight)])  # the weight's wrench on the gripper, about G
    return np.linalg.solve(k, w)
