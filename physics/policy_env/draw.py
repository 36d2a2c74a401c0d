"""The closed-loop crayon drawing task (the paper's Task 2, Table IV): draw a cross with a held crayon.

A crayon is held as in `simulate` (the world's pads, gains and grasp draws), leaning `tilt` from vertical about
the world x axis, its top towards world -y. The cross is a fixture of the robot's home, as scraping's lane is:
its first arm runs `arm` from where the tip starts along world -y (the crayon pulled like a pen, tip trailing),
its second arm crosses the first's middle along world +x. The pads hold a round crayon weakly about their own
normal (the gel's torsion): drawn sideways, the tip's friction turned the crayon some 60 degrees in the grasp
(docs/policy.md), so the expert turns its wrist a quarter turn about the vertical between the arms and pulls the
second arm as well, the crayon's top then leaning towards +x. The surface (the table) differs in
height between trials and the rig measures it once with its error; the tip starts at the same height in the
world every trial (`start_height`).

Metrics from the world's true state (Table IV; docs/policy.md):
- consistency: the share of the cross's path (points `path_spacing` apart along both arms) that the tip passed
  within `trace_radius` of while the surface's true normal force on it lay in [band_low, band_high] (a visible
  trace that does not snap the crayon);
- snapped: the normal force exceeded `break_force`: the crayon snaps and the trial ends there;
- success: consistency >= `success_consistency`, no snap and no slip in the grasp (as scraping's).

The scripted expert sees privileged state (the true surface height, the tip's true position, the true normal
force) and regulates the force to `target_force` while it draws each arm, hopping between them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from physics.environment import Environment
from physics.policy_env.scene import ClosedLoopScene
from physics.policy_env.scrape import (
    ACTION_DIM,
    Policy,
    Privileged,
    Rig,
    TrialRecord,
    drive,
    edge_start,
    lowest_points,
    press_step,
    record_of,
    slip_check,
)
from physics.policy_env.sensing import RigView
from physics.scene import EpisodeSpec, SceneConfig, draw_episode
from physics.tools import ToolGeometry
from physics.world import observe_points, observe_table
from schemas.params.policy import MIN_CLEARANCE, DrawParams

_D = DrawParams()
PULL = np.array([0.0, -1.0])  # the first arm's direction (world xy): towards the crayon's top, tip trailing
ACROSS = np.array([1.0, 0.0])  # the second arm's: towards the top after a quarter turn about +z
QUARTER = 0.5 * np.pi


@dataclass(frozen=True)
class DrawConfig:
    """The task's physical constants and the expert's gains (defaults and bounds: schemas/params/policy.py,
    reasoning: docs/policy.md)."""

    control_hz: float = _D.control_hz
    steps: int = _D.steps
    tilt: float = _D.tilt
    start_height: float = _D.start_height
    arm: float = _D.arm
    contact_force: float = _D.contact_force
    band_low: float = _D.band_low
    band_high: float = _D.band_high
    break_force: float = _D.break_force
    trace_radius: float = _D.trace_radius
    path_spacing: float = _D.path_spacing
    success_consistency: float = _D.success_consistency
    grip_friction: float = _D.grip_friction
    target_force: float = _D.target_force
    speed: float = _D.speed
    travel_speed: float = _D.travel_speed
    descent: float = _D.descent
    force_gain: float = _D.force_gain
    tip_stiffness: float = _D.tip_stiffness
    max_press_step: float = _D.max_press_step
    overshoot: float = _D.overshoot
    hop: float = _D.hop
    turn_rate: float = _D.turn_rate
    lift: float = _D.lift


@dataclass(frozen=True)
class DrawTrial:
    """One trial's initial state: the tool, the scene spec ('hold' at the start), the cross, what the rig sees."""

    tool_index: int
    spec: EpisodeSpec
    cross: np.ndarray  # (2, 2, 2) per arm its start and end, world xy (m), in drawing order
    table_observed: float  # m, the rig's one measurement of the surface height
    scan_points: np.ndarray  # (P, 3) the tool as the rig scanned it, tool frame, with the scan's noise
    seed: int  # of the trial's sensor streams (physics.policy_env.sensing)

    @property
    def table_z(self) -> float:
        return self.spec.environment.table_z


def cross_of(tip: np.ndarray, arm: float) -> np.ndarray:
    """(2, 2, 2) the cross a trial starting with the tip at `tip` (xy) draws: the pulled arm, then the one across
    it through its middle."""
    tip = np.asarray(tip, dtype=np.float64)[:2]
    mid = tip + 0.5 * arm * PULL
    return np.stack([[tip, tip + arm * PULL], [mid - 0.5 * arm * ACROSS, mid + 0.5 * arm * ACROSS]])


def cross_path(cross: np.ndarray, spacing: float) -> np.ndarray:
    """(N, 2) points along both arms, about `spacing` apart, both ends of each arm included."""
    pts = []
    for start, end in cross:
        n = max(int(np.ceil(np.linalg.norm(end - start) / spacing)), 1) + 1
        pts.append(start + np.linspace(0.0, 1.0, n)[:, None] * (end - start))
    return np.concatenate(pts)


def draw_trial(
    tool: ToolGeometry,
    tool_index: int,
    table_z: float,
    rng: np.random.Generator,
    cfg: SceneConfig,
    task: DrawConfig,
    view: RigView,
    scan_points: np.ndarray,
) -> DrawTrial:
    """A trial's initial state on a surface at `table_z` from rng alone, in a fixed draw order (same rng state ->
    same trial)."""
    table_z = float(table_z)
    clearance = task.start_height - table_z  # the start is fixed in the world: the surface's height is to be found
    if clearance < MIN_CLEARANCE:
        raise ValueError(
            f"surface at {table_z} m: expected it at least {MIN_CLEARANCE} m below the start height "
            f"{task.start_height} m"
        )
    spec = draw_episode("crayon", tool, Environment(table_z=table_z), rng, cfg, task="hold")
    spec = dataclasses.replace(
        spec, centre_xy=(0.0, 0.0), heading=0.0, tilt=task.tilt, stroke_angle=np.pi, approach_height=clearance
    )
    spec = dataclasses.replace(spec, duration=0.0)
    cross = cross_of(edge_start(tool, spec), task.arm)
    observed = observe_table(table_z, view.table_height_error, rng)
    points = observe_points(scan_points, view.tool_point_noise, rng)
    return DrawTrial(tool_index, spec, cross, observed, points, int(rng.integers(2**31)))


# ---------------------------------------------------------------------------------------------- the expert
class DrawExpert:
    """Per arm: descend onto its start, press into the band, draw it at `speed` regulating the true normal force;
    between the arms hop, turn the wrist a quarter turn about +z and travel; after the last, lift. A delta command
    per control step."""

    def __init__(self, task: DrawConfig, cross: np.ndarray) -> None:
        self.task, self.cross = task, np.asarray(cross, dtype=np.float64)
        self.arm, self.phase, self.turned = 0, "descend", 0.0
        self.dt = 1.0 / task.control_hz

    def _toward(self, tip: np.ndarray, goal: np.ndarray, speed: float) -> np.ndarray:
        step = goal - tip[:2]
        dist = float(np.linalg.norm(step))
        return step if dist <= speed * self.dt else step * (speed * self.dt / dist)

    def __call__(self, priv: Privileged) -> np.ndarray:
        k = self.task
        a = np.zeros(ACTION_DIM)
        fz = float(priv.force[2])
        tip = priv.edge
        height = float(tip[2] - priv.table_z)
        start, end = self.cross[min(self.arm, len(self.cross) - 1)]
        if self.phase == "descend":
            if fz > k.contact_force:
                self.phase = "draw"
            else:  # fast while clear, the last millimetre slowly, held over the arm's start
                a[:2] = self._toward(tip, start, k.travel_speed)
                a[2] = -min(k.descent * self.dt, max(height - 0.001, 0.0) + 0.001)
                return a
        if self.phase == "draw":
            u = (end - start) / np.linalg.norm(end - start)
            along = float((tip[:2] - start) @ u)
            if along >= np.linalg.norm(end - start) + k.overshoot:
                self.arm += 1
                self.phase = "hop" if self.arm < len(self.cross) else "lift"
            else:
                if fz >= k.band_low:  # move on only with a trace: the arm's start is drawn too
                    off = tip[:2] - (start + along * u)
                    a[:2] = k.speed * self.dt * u - 0.5 * (off - (off @ u) * u)  # halve the cross-track error
                a[2] = press_step(k.target_force, fz, k.force_gain, k.tip_stiffness, k.max_press_step)
                return a
        if self.phase == "hop":
            if height < 0.8 * k.hop:
                a[2] = min(k.descent * self.dt, k.hop - height)
                return a
            self.phase = "turn"
        if self.phase == "turn":
            if self.turned < QUARTER - 1e-9:
                a[5] = min(k.turn_rate * self.dt, QUARTER - self.turned)
                self.turned += a[5]
                return a
            self.phase = "travel"
        if self.phase == "travel":
            if np.linalg.norm(start - tip[:2]) > 0.001:
                a[:2] = self._toward(tip, start, k.travel_speed)
                a[2] = float(np.clip(k.hop - height, -k.descent * self.dt, k.descent * self.dt))
                return a
            self.phase = "descend"
            return self(priv)
        if self.phase == "lift" and height < k.lift:
            a[2] = min(k.descent * self.dt, k.lift - height)
        return a


# ---------------------------------------------------------------------------------------------- a trial
@dataclass(frozen=True)
class DrawOutcome(TrialRecord):
    """A trial's result (Table IV per trial) and its record (edge_path: the crayon's tip, its lowest point;
    force_path: the surface's)."""

    success: bool
    snapped: bool
    slipped: bool
    consistency: float


def consistency(tip: np.ndarray, normal: np.ndarray, cross: np.ndarray, task: DrawConfig) -> float:
    """The share of the cross's path within `trace_radius` (in the plane) of a frame's tip whose normal force lay in
    the band: tip (F, 3), normal (F,)."""
    path = cross_path(cross, task.path_spacing)
    marking = tip[(normal >= task.band_low) & (normal <= task.band_high), :2]
    if not len(marking):
        return 0.0
    gap = np.linalg.norm(path[:, None, :] - marking[None, :, :], axis=-1).min(axis=1)
    return float(np.mean(gap <= task.trace_radius))


def run_trial(
    tool: ToolGeometry,
    trial: DrawTrial,
    cfg: SceneConfig,
    task: DrawConfig,
    view: RigView,
    policy: Policy | None = None,
) -> DrawOutcome:
    """Run a trial in closed loop: observe, act, step; the expert when no policy is given (physics.policy_env.scrape
    .run_trial's contract). It ends early at a snap or a slip."""
    scene = ClosedLoopScene(tool, trial.spec, cfg, task.control_hz)
    expert = DrawExpert(task, trial.cross)
    slipping = slip_check(2.0 * task.grip_friction * trial.spec.preload, lambda sc: sc.log.force[-1])

    def stop(sc: ClosedLoopScene) -> str | None:
        # a snap is an instant: any frame of the step; the grasp's slip as scraping checks it
        snap = max(f[2] for f in sc.log.force[-sc.frames_per_control :]) > task.break_force
        return "snap" if snap else slipping(sc)

    rig = Rig(trial, view)
    loop = drive(scene, rig, policy or (lambda obs, priv: expert(priv)), task.steps, stop)
    record = record_of(scene, rig, loop)
    force = scene.log.stack("force")
    tip = lowest_points(tool, record["true_tool_pose"])
    # the trial ends at a snap: the frames up to it count
    share = consistency(tip, force[:, 2], trial.cross, task)
    snapped, slipped = loop.ended == "snap", loop.ended == "slip"
    return DrawOutcome(
        bool(share >= task.success_consistency and not snapped and not slipped),
        snapped,
        slipped,
        share,
        edge_path=tip,
        force_path=force,
        **record,
    )
