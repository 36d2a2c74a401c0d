"""The closed-loop peeling task (the paper's Task 3, Table V): peel along a carrot-like body with a held peeler.

A Y-peeler is held as in `simulate` (the world's pads, gains and grasp draws), leaning `tilt` with the handle
trailing the stroke, which runs along world +y, the blade across it. A carrot lies on the table: a tapered body
(the convex hull of two vertical circles, so its underside lies flat on the table and its top falls from the
thick end to the thin one), of random thick-end radius, taper and length, its axis turned up to `yaw_jitter` off
the stroke and shifted up to `offset_jitter` across it. The blade starts at the same height in the world every
trial (`start_height`) above the stroke's start, `start_along` from the carrot's thick end; the table's height
differs between trials and the rig measures it once with its error, and scans the carrot's upper surface.

Metrics from the world's true state (Table V; docs/policy.md), the load being the carrot's true vertical force
on the tool:
- contact: the blade touched the carrot (load above `contact_force`) in some frame;
- cut-in: the blade stayed loaded (load at least `load_force`) for `cut_in_time` without a break;
- peel length: the path along the carrot's axis the blade's middle travelled between consecutive loaded frames;
- success: a cut-in, a peel length of at least `success_share` of the stroke and no slip in the grasp.

The scripted expert sees privileged state (the carrot's true shape and pose, the blade's true pose, the true
load) and regulates the load to `target_force` along the carrot's axis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import trimesh

from physics.environment import Environment
from physics.labels import EnvironmentSDF, contact_probability
from physics.policy_env.scene import Body, ClosedLoopScene
from physics.policy_env.scrape import (
    ACTION_DIM,
    Policy,
    Privileged,
    Rig,
    TrialRecord,
    drive,
    press_step,
    record_of,
    slip_check,
)
from physics.policy_env.sensing import RigView
from physics.rotations import quat_to_matrix
from physics.scene import EpisodeSpec, SceneConfig, draw_episode, plan_trajectories
from physics.tools import ToolGeometry
from physics.world import observe_points, observe_table
from schemas.params.policy import MIN_CLEARANCE, PeelParams

_D = PeelParams()
SECTIONS = 32  # vertices per end circle of the carrot's hull
SCAN_RINGS, SCAN_AROUND = 16, 8  # the rig's scan of the carrot: rings along it, points over its upper half


@dataclass(frozen=True)
class PeelConfig:
    """The task's physical constants and the expert's gains (defaults and bounds: schemas/params/policy.py,
    reasoning: docs/policy.md)."""

    control_hz: float = _D.control_hz
    steps: int = _D.steps
    tilt: float = _D.tilt
    start_height: float = _D.start_height
    carrot_radius: tuple[float, float] = _D.carrot_radius
    carrot_taper: tuple[float, float] = _D.carrot_taper
    carrot_length: tuple[float, float] = _D.carrot_length
    yaw_jitter: float = _D.yaw_jitter
    offset_jitter: float = _D.offset_jitter
    stroke: float = _D.stroke
    start_along: float = _D.start_along
    contact_force: float = _D.contact_force
    load_force: float = _D.load_force
    cut_in_time: float = _D.cut_in_time
    success_share: float = _D.success_share
    grip_friction: float = _D.grip_friction
    target_force: float = _D.target_force
    speed: float = _D.speed
    descent: float = _D.descent
    force_gain: float = _D.force_gain
    blade_stiffness: float = _D.blade_stiffness
    max_press_step: float = _D.max_press_step
    lift: float = _D.lift


@dataclass(frozen=True)
class Carrot:
    """A tapered body on the table: the axis from `start` (the thick end, world xy) along the unit `axis` (xy)
    for `length`; radius `radius` there, falling linearly to `taper` times it at the thin end."""

    start: np.ndarray  # (2,)
    axis: np.ndarray  # (2,)
    length: float
    radius: float
    taper: float
    table_z: float

    def radius_at(self, s: np.ndarray | float) -> np.ndarray:
        """The radius at axial coordinates s (m from the thick end), clipped to the body."""
        f = np.clip(np.asarray(s, dtype=np.float64) / self.length, 0.0, 1.0)
        return self.radius * (1.0 - (1.0 - self.taper) * f)

    def along(self, xy: np.ndarray) -> np.ndarray:
        """Axial coordinate (m from the thick end) of world points (..., 2 or 3)."""
        return (np.asarray(xy)[..., :2] - self.start) @ self.axis

    def across(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance (m) of world points (..., 2 or 3) from the axis, in the plane."""
        normal = np.array([self.axis[1], -self.axis[0]])
        return (np.asarray(xy)[..., :2] - self.start) @ normal

    def top(self, s: np.ndarray | float) -> np.ndarray:
        """The height of the body's top line at axial coordinates s."""
        return self.table_z + 2.0 * self.radius_at(s)

    def vertices(self) -> np.ndarray:
        """(2 SECTIONS, 3) the hull's vertices, W: a vertical circle at each end, resting on the table."""
        a = np.linspace(0.0, 2.0 * np.pi, SECTIONS, endpoint=False)
        normal = np.array([self.axis[1], -self.axis[0], 0.0])
        out = []
        for s in (0.0, self.length):
            r = float(self.radius_at(s))
            centre = np.array([*(self.start + s * self.axis), self.table_z + r])
            out.append(centre + r * (np.cos(a)[:, None] * normal + np.sin(a)[:, None] * np.array([0.0, 0.0, 1.0])))
        return np.concatenate(out)

    def upper_surface(self) -> np.ndarray:
        """(SCAN_RINGS SCAN_AROUND, 3) points on the upper half of the body, W: what a camera above sees."""
        s = np.linspace(0.0, self.length, SCAN_RINGS)
        a = np.linspace(0.0, np.pi, SCAN_AROUND)
        r = self.radius_at(s)[:, None]
        normal = np.array([self.axis[1], -self.axis[0]])
        xy = self.start + s[:, None, None] * self.axis + (r * np.cos(a))[..., None] * normal
        z = self.table_z + r * (1.0 + np.sin(a))
        return np.concatenate([xy, z[..., None]], axis=-1).reshape(-1, 3)

    def params(self) -> np.ndarray:
        """(7,) thick end xy, axis xy, length, radius, taper: task_demos.zarr's `carrot` row."""
        return np.array([*self.start, *self.axis, self.length, self.radius, self.taper], dtype=np.float64)

    @classmethod
    def from_params(cls, v: np.ndarray, table_z: float) -> Carrot:
        v = np.asarray(v, dtype=np.float64)
        return cls(v[0:2], v[2:4], float(v[4]), float(v[5]), float(v[6]), float(table_z))

    @classmethod
    def from_scan(cls, points: np.ndarray, table_z: float) -> Carrot:
        """The carrot as the rig measures it: fitted to its scan of the upper surface (C, 3), W, on the table
        at the rig's measured height. The axis is the scan's principal direction in the plane; each point's
        radius is that of the circle resting on the table through it (across² + h² = 2 h r, h its height
        above the table), and the radius is fitted linear along the axis, the thick end first."""
        pts = np.asarray(points, dtype=np.float64)
        xy = pts[:, :2]
        centre = xy.mean(axis=0)
        _, vecs = np.linalg.eigh(np.cov((xy - centre).T))
        axis = vecs[:, -1]
        s = (xy - centre) @ axis
        across = (xy - centre) @ np.array([axis[1], -axis[0]])
        h = np.maximum(pts[:, 2] - table_z, 1e-4)  # a point at or below the measured table: the scan's noise
        r = (across**2 + h**2) / (2.0 * h)
        slope, r0 = np.polyfit(s, r, 1)
        if slope > 0:  # the thick end first
            axis, s, slope = -axis, -s, -slope
        lo, hi = float(s.min()), float(s.max())
        thick = max(float(r0 + slope * lo), 1e-4)
        taper = float(np.clip((r0 + slope * hi) / thick, 1e-3, 1.0))
        return cls(centre + lo * axis, axis, hi - lo, thick, taper, float(table_z))

    def hull(self) -> trimesh.Trimesh:
        """The body's closed convex mesh, W (the same hull pybullet collides with)."""
        return trimesh.convex.convex_hull(self.vertices())


def scanned_mesh(points: np.ndarray, table_z: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the environment the rig measured on peeling: the table at its measured height and
    the carrot fitted to its scan. The contact-field model samples this surface near the tool, so the two
    meshes side by side do (the union's only difference is the carrot's underside along the table)."""
    m = trimesh.util.concatenate([Environment(table_z=table_z).mesh(), Carrot.from_scan(points, table_z).hull()])
    return np.asarray(m.vertices), np.asarray(m.faces)


def carrot_sdf(carrot: Carrot) -> EnvironmentSDF:
    """The signed distance to the carrot's true body (the world's truth, for oracle-cf)."""
    return EnvironmentSDF(carrot.hull())


def oracle_contact(
    points_tool: np.ndarray,
    true_pose: np.ndarray,
    sdf: EnvironmentSDF,
    force: np.ndarray,
    k: float,
    half_gap: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The world's contact field on a carrot (scraping's oracle_contact with the carrot for the table): each
    scanned point's contact probability from its true signed distance to the carrot's body (`carrot_sdf`), and
    the carrot's true total force on the tool shared among the points by that probability."""
    world = points_tool @ quat_to_matrix(true_pose[3:]).T + true_pose[:3]
    prob = contact_probability(sdf.signed_distance(world), k=k, half_gap=half_gap)
    share = prob / prob.sum() if prob.sum() > 1e-9 else np.zeros_like(prob)
    return prob, share[:, None] * np.asarray(force)[None, :]


@dataclass(frozen=True)
class PeelTrial:
    """One trial's initial state: the tool, the scene spec ('hold' at the start), the carrot, what the rig sees."""

    tool_index: int
    spec: EpisodeSpec
    carrot: Carrot
    table_observed: float  # m, the rig's one measurement of the table height
    carrot_points: np.ndarray  # (C, 3) the carrot's upper surface as the rig scanned it, W, with the scan's noise
    scan_points: np.ndarray  # (P, 3) the tool as the rig scanned it, tool frame, with the scan's noise
    seed: int  # of the trial's sensor streams (physics.policy_env.sensing)

    @property
    def table_z(self) -> float:
        return self.spec.environment.table_z


def draw_trial(
    tool: ToolGeometry,
    tool_index: int,
    table_z: float,
    rng: np.random.Generator,
    cfg: SceneConfig,
    task: PeelConfig,
    view: RigView,
    scan_points: np.ndarray,
) -> PeelTrial:
    """A trial's initial state on a table at `table_z` from rng alone, in a fixed draw order (same rng state ->
    same trial)."""
    table_z = float(table_z)
    spec = draw_episode("peeler", tool, Environment(table_z=table_z), rng, cfg, task="hold")
    radius = float(rng.uniform(*task.carrot_radius))
    taper = float(rng.uniform(*task.carrot_taper))
    length = float(rng.uniform(*task.carrot_length))
    yaw = float(rng.uniform(-task.yaw_jitter, task.yaw_jitter))
    offset = float(rng.uniform(-task.offset_jitter, task.offset_jitter))
    clearance = task.start_height - table_z  # the start is fixed in the world: the carrot's top is to be found
    if clearance - 2.0 * radius < MIN_CLEARANCE:
        raise ValueError(
            f"table at {table_z} m with a carrot {2.0 * radius} m high: expected its top at least {MIN_CLEARANCE} m "
            f"below the start height {task.start_height} m"
        )
    spec = dataclasses.replace(
        spec, centre_xy=(0.0, 0.0), heading=0.0, tilt=task.tilt, stroke_angle=0.0, approach_height=clearance
    )
    spec = dataclasses.replace(spec, duration=0.0)
    tool_traj, _ = plan_trajectories(tool, spec)
    blade = tool_traj.positions[0, :2]  # the tool frame's origin: the middle of the blade's lower edge
    axis = np.array([-np.sin(yaw), np.cos(yaw)])
    normal = np.array([axis[1], -axis[0]])
    start = blade + offset * normal - task.start_along * axis
    carrot = Carrot(start, axis, length, radius, taper, table_z)
    observed = observe_table(table_z, view.table_height_error, rng)
    carrot_points = observe_points(carrot.upper_surface(), view.tool_point_noise, rng)
    points = observe_points(scan_points, view.tool_point_noise, rng)
    return PeelTrial(tool_index, spec, carrot, observed, carrot_points, points, int(rng.integers(2**31)))


# ---------------------------------------------------------------------------------------------- the expert
class PeelExpert:
    """Descend onto the carrot over the stroke's start, press to a cut, peel along the axis at `speed` regulating
    the true load, lift. A delta command per control step."""

    def __init__(self, task: PeelConfig, carrot: Carrot) -> None:
        self.task, self.carrot = task, carrot
        self.phase = "descend"
        self.dt = 1.0 / task.control_hz
        self.end = task.start_along + task.stroke
        self.lift_from = 0.0

    def __call__(self, priv: Privileged) -> np.ndarray:
        k, c = self.task, self.carrot
        a = np.zeros(ACTION_DIM)
        load = float(priv.body_force[2]) if priv.body_force is not None else 0.0
        blade = priv.tool_pose[:3, 3]
        s = float(c.along(blade))
        normal = np.array([c.axis[1], -c.axis[0]])
        steer = -0.5 * float(c.across(blade)) * normal  # halve the offset from the axis each step
        if self.phase == "descend":
            if load > k.contact_force:
                self.phase = "peel"
            else:  # fast while clear of the carrot's top, the last millimetre slowly, steered over the axis
                height = float(priv.edge[2] - c.top(s))
                a[:2] = steer
                a[2] = -min(k.descent * self.dt, max(height - 0.001, 0.0) + 0.001)
                return a
        if self.phase == "peel":
            if s >= self.end:
                self.phase = "lift"
                self.lift_from = float(priv.edge[2])
            else:
                if load >= k.load_force:  # move on only while cutting
                    a[:2] = k.speed * self.dt * c.axis + steer
                a[2] = press_step(k.target_force, load, k.force_gain, k.blade_stiffness, k.max_press_step)
                return a
        if self.phase == "lift":
            rise = float(priv.edge[2]) - self.lift_from
            if rise < k.lift:
                a[2] = min(k.descent * self.dt, k.lift - rise)
        return a


# ---------------------------------------------------------------------------------------------- a trial
@dataclass(frozen=True)
class PeelOutcome(TrialRecord):
    """A trial's result (Table V per trial) and its record (edge_path: the middle of the blade's lower edge, the
    tool frame's origin; force_path: the carrot's)."""

    success: bool
    contact: bool
    cut_in: bool
    slipped: bool
    peel_length: float  # m


def peel_metrics(
    blade: np.ndarray, load: np.ndarray, carrot: Carrot, task: PeelConfig, record_hz: float
) -> tuple[bool, bool, float]:
    """(contact, cut-in, peel length in m) of a trial's frames: the blade's middle (F, 3), the load (F,)."""
    contact = bool(np.any(load > task.contact_force))
    loaded = load >= task.load_force
    # the longest run of loaded frames: its span in time is (run - 1) frame periods
    edges = np.flatnonzero(np.diff(np.concatenate([[0], loaded.astype(np.int8), [0]])))
    longest = int((edges[1::2] - edges[::2]).max()) if len(edges) else 0
    cut_in = longest >= 1 and (longest - 1) / record_hz >= task.cut_in_time - 1e-9
    s = carrot.along(blade)
    both = loaded[1:] & loaded[:-1]
    return contact, bool(cut_in), float(np.abs(np.diff(s))[both].sum())


def run_trial(
    tool: ToolGeometry,
    trial: PeelTrial,
    cfg: SceneConfig,
    task: PeelConfig,
    view: RigView,
    policy: Policy | None = None,
) -> PeelOutcome:
    """Run a trial in closed loop: observe, act, step; the expert when no policy is given (physics.policy_env.scrape
    .run_trial's contract). It ends early at a slip."""
    scene = ClosedLoopScene(tool, trial.spec, cfg, task.control_hz, body=Body(trial.carrot.vertices()))
    expert = PeelExpert(task, trial.carrot)
    # the grasp holds the table's and the carrot's force together
    stop = slip_check(
        2.0 * task.grip_friction * trial.spec.preload, lambda sc: sc.log.force[-1] + sc.log.body_force[-1]
    )
    rig = Rig(trial, view)
    loop = drive(scene, rig, policy or (lambda obs, priv: expert(priv)), task.steps, stop)
    record = record_of(scene, rig, loop)
    blade, force = record["true_tool_pose"][:, :3], scene.log.stack("body_force")
    contact, cut_in, length = peel_metrics(blade, force[:, 2], trial.carrot, task, cfg.record_hz)
    slipped = loop.ended == "slip"
    return PeelOutcome(
        bool(cut_in and length >= task.success_share * task.stroke and not slipped),
        contact,
        cut_in,
        slipped,
        length,
        edge_path=blade,
        force_path=force,
        **record,
    )
