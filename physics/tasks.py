"""Scripted hand trajectories for the dynamics scene: waypoints of the tool's nominal pose, minimum-jerk between.

The script is written for the tool (where its working end should be), then mapped to the commanded pose of
the gripper frame G through the rest grasp transform, so the same script works for every tool instance.
Pure numpy, no pybullet: the stage and the tests can build and inspect trajectories without a physics client.

Conventions: world z up; R_WT = Rz(heading) Rx(tilt), so tilt leans the tool's long axis about its own x
(the blade's width axis) and the handle trails the stroke direction Rz(heading + stroke_angle) y when
stroke_angle = 0 ("edge leading"). Heights are clearances of the tool's lowest hull vertex above the
contact surface (negative = commanded press depth below it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.rotations import matrix_to_quat, matrix_to_rotvec, quat_to_matrix, rot_x, rot_z, rotvec_to_matrix  # noqa: F401

TASKS: tuple[str, ...] = ("scrape", "draw", "peel", "press", "hold")
DEFAULT_TASK: dict[str, str] = {"scraper": "scrape", "crayon": "draw", "peeler": "peel"}

HOLD_S = 0.2  # rest at the start and end: a clean approach baseline and a settled lift
APPROACH_S = 0.8
PRESS_S = 0.4
LIFT_S = 0.5
HOP_HEIGHT = 0.01  # crayon lift between the two strokes of the cross
HOP_S = 0.3
TRAVEL_S = 0.5


# ---------------------------------------------------------------------------------------------
# rotations (vectorized, float64)
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# waypoints and minimum-jerk evaluation
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """Piecewise minimum-jerk path through poses: times (W,), positions (W, 3), rotations (W, 3, 3).

    Before the first and after the last waypoint the pose is held.
    """

    times: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position (N, 3), velocity (N, 3), rotation (N, 3, 3), angular velocity (N, 3, world) at times t."""
        t = np.asarray(t, dtype=np.float64)
        seg = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[seg], self.times[seg + 1]
        span = np.maximum(t1 - t0, 1e-12)
        s = np.clip((t - t0) / span, 0.0, 1.0)
        # minimum jerk: zero velocity and acceleration at every waypoint, so the impedance sees smooth targets
        h = s**3 * (10 - 15 * s + 6 * s * s)
        dh = np.where((t >= t0) & (t <= t1), 30 * s * s * (1 - s) ** 2 / span, 0.0)
        p0, p1 = self.positions[seg], self.positions[seg + 1]
        pos = p0 + h[:, None] * (p1 - p0)
        vel = dh[:, None] * (p1 - p0)
        r0, r1 = self.rotations[seg], self.rotations[seg + 1]
        rel = matrix_to_rotvec(np.swapaxes(r0, -1, -2) @ r1)  # body-frame rotation from r0 to r1
        rot = r0 @ rotvec_to_matrix(h[:, None] * rel)
        omega = np.einsum("nij,nj->ni", r0, dh[:, None] * rel)  # constant axis: world = r0 * body
        return pos, vel, rot, omega


class _Builder:
    """Accumulates waypoints of the tool's nominal pose as (clearance, xy) at a fixed orientation."""

    def __init__(self, surface: float, z_low: float, rot: np.ndarray):
        self.surface, self.z_low, self.rot = surface, z_low, rot
        self.times: list[float] = []
        self.points: list[np.ndarray] = []

    def to(self, dt: float, xy: np.ndarray, clearance: float) -> None:
        z = self.surface + clearance - self.z_low  # tool origin height that puts the lowest vertex there
        t = (self.times[-1] + dt) if self.times else 0.0
        self.times.append(t)
        self.points.append(np.array([xy[0], xy[1], z], dtype=np.float64))

    def hold(self, dt: float) -> None:
        self.times.append(self.times[-1] + dt)
        self.points.append(self.points[-1].copy())

    def build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(self.times)
        return np.array(self.times), np.stack(self.points), np.broadcast_to(self.rot, (n, 3, 3)).copy()


def tool_trajectory(
    task: str,
    hull_vertices: np.ndarray,
    surface_z: float,
    centre_xy: np.ndarray,
    heading: float,
    tilt: float,
    stroke_angle: float,
    stroke_length: float,
    stroke_speed: float,
    press_depth: float,
    approach_height: float,
    lift_height: float,
    hover_height: float = 0.0,
) -> Trajectory:
    """Nominal tool-frame trajectory (world) for one task; see the module docstring for the geometry.

    hover_height > 0 (scrape and peel): the stroke glides at that clearance over its first and last third and
    presses only in the middle one, so the episode holds frames near the surface without touch."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    if hover_height < 0.0:
        raise ValueError(f"hover_height must be >= 0 (a clearance), got {hover_height}")
    rot = rot_z(heading) @ rot_x(tilt)
    z_low = float((hull_vertices @ rot.T)[:, 2].min())
    b = _Builder(surface_z, z_low, rot)
    c = np.asarray(centre_xy, dtype=np.float64)
    d = (rot_z(heading + stroke_angle) @ np.array([0.0, 1.0, 0.0]))[:2]
    stroke_s = stroke_length / stroke_speed
    if task == "hold":
        b.to(0.0, c, approach_height)
        b.hold(HOLD_S)
        return Trajectory(*b.build())
    if task == "draw":  # a cross: a stroke along d, a hop, a stroke across it, both centred on c
        e = np.array([-d[1], d[0]])
        b.to(0.0, c - 0.5 * stroke_length * d, approach_height)
        b.hold(HOLD_S)
        b.to(APPROACH_S, c - 0.5 * stroke_length * d, 0.0)
        b.to(PRESS_S, c - 0.5 * stroke_length * d, -press_depth)
        b.to(stroke_s, c + 0.5 * stroke_length * d, -press_depth)
        b.to(HOP_S, c + 0.5 * stroke_length * d, HOP_HEIGHT)
        b.to(TRAVEL_S, c - 0.5 * stroke_length * e, HOP_HEIGHT)
        b.to(HOP_S, c - 0.5 * stroke_length * e, 0.0)
        b.to(PRESS_S, c - 0.5 * stroke_length * e, -press_depth)
        b.to(stroke_s, c + 0.5 * stroke_length * e, -press_depth)
        b.to(LIFT_S, c + 0.5 * stroke_length * e, lift_height)
        b.hold(HOLD_S)
        return Trajectory(*b.build())
    start = c - 0.5 * stroke_length * d if task != "press" else c
    end = c + 0.5 * stroke_length * d
    b.to(0.0, start, approach_height)
    b.hold(HOLD_S)
    if hover_height > 0.0 and task != "press":
        _hovering_stroke(b, start, end, stroke_s, press_depth, hover_height, lift_height)
        return Trajectory(*b.build())
    b.to(APPROACH_S, start, 0.0)
    b.to(PRESS_S, start, -press_depth)
    if task == "press":  # a static press, held: for statics and calibration-like checks
        b.hold(stroke_s)
        return Trajectory(*b.build())
    # scrape and peel: approach, press, drag along d, lift
    b.to(stroke_s, end, -press_depth)
    b.to(LIFT_S, end, lift_height)
    b.hold(HOLD_S)
    return Trajectory(*b.build())


def _hovering_stroke(
    b: _Builder,
    start: np.ndarray,
    end: np.ndarray,
    stroke_s: float,
    press_depth: float,
    hover: float,
    lift_height: float,
) -> None:
    """A stroke that lifts and hovers: down to the hover clearance, glide a third, press, drag a third, rise back
    to the hover clearance, glide the last third, lift."""
    a, z = start + (end - start) / 3.0, start + 2.0 * (end - start) / 3.0
    b.to(APPROACH_S, start, hover)
    b.to(stroke_s / 3.0, a, hover)
    b.to(PRESS_S, a, -press_depth)
    b.to(stroke_s / 3.0, z, -press_depth)
    b.to(PRESS_S, z, hover)
    b.to(stroke_s / 3.0, end, hover)
    b.to(LIFT_S, end, lift_height)
    b.hold(HOLD_S)


def hand_trajectory(tool_traj: Trajectory, grasp_in_tool: np.ndarray) -> Trajectory:
    """Map a tool-frame trajectory to the commanded gripper-frame trajectory: X_WG = X_WT X_TG (4x4)."""
    rot = tool_traj.rotations @ grasp_in_tool[:3, :3]
    pos = tool_traj.positions + np.einsum("nij,j->ni", tool_traj.rotations, grasp_in_tool[:3, 3])
    return Trajectory(tool_traj.times.copy(), pos, rot)
