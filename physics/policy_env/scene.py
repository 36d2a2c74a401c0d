"""A closed-loop scene: the held tool of physics.simulation driven one control step at a time, plus loose bodies.

physics.simulation plays a whole scripted trajectory; a policy instead commands the next gripper pose after
seeing the last observation. This module keeps simulation's pybullet world and coupling (the same `_setup`,
pads, hand impedance and compiled substep, so the tool is held exactly as in `simulate`) and replaces the
precomputed targets with a segment per control step: the commanded pose moves linearly from the previous
command to the new one over the control period (a constant-velocity target, as a Cartesian impedance
controller at 10 Hz sees its set-point stream). Loose rigid boxes (debris) can be added to the table, and a
static convex body on it (the peeling task's carrot).

Per frame (the scene's record_hz) it records the hand pose, the in-hand displacement and its rate (what the
gel reads), the true tool pose and the true tool-environment contact force (the privileged state an expert
may use and the metrics are computed from).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from physics.quiet import quiet_output

with quiet_output():
    import pybullet as p

from physics.pads import PadModel
from physics.rotations import matrix_to_quat, quat_to_matrix, rotvec_to_matrix
from physics.scene import EpisodeSpec, SceneConfig, SimulationUnstable, pose_matrix, rest_grasp
from physics.simulation import _client, _setup  # the scripted scene's own world and coupling, reused unchanged
from physics.tools import ToolGeometry


@dataclass(frozen=True)
class Debris:
    """Loose boxes on the table: centres (N, 3) in W, edge length (m), mass (kg) and friction of each."""

    centres: np.ndarray
    size: float
    mass: float
    friction: float


@dataclass(frozen=True)
class Body:
    """A static convex body on the table: the convex hull of `vertices` (V, 3) in W. Its friction is the scene's
    convention for the environment (pybullet multiplies the pair's: 1.0 here, so the tool's value decides)."""

    vertices: np.ndarray


@dataclass
class FrameLog:
    """What the scene recorded so far, one row per frame (lists, stacked on read)."""

    t: list[float] = dataclasses.field(default_factory=list)
    hand_pose: list[np.ndarray] = dataclasses.field(default_factory=list)  # (7,) G in W, the joints' view
    command_pose: list[np.ndarray] = dataclasses.field(default_factory=list)  # (7,) commanded G
    tool_pose: list[np.ndarray] = dataclasses.field(default_factory=list)  # (7,) true tool frame in W
    rel: list[np.ndarray] = dataclasses.field(default_factory=list)  # (12,) delta, delta_dot (G)
    force: list[np.ndarray] = dataclasses.field(default_factory=list)  # (3,) true table force on the tool, W
    debris: list[np.ndarray] = dataclasses.field(default_factory=list)  # (N, 3) debris centres
    body_force: list[np.ndarray] = dataclasses.field(default_factory=list)  # (3,) the body's force on the tool, W

    def stack(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=np.float64)


class ClosedLoopScene:
    """One trial: the tool held at `start` (the spec's 'hold' pose), stepped by commanded gripper poses."""

    def __init__(
        self,
        tool: ToolGeometry,
        spec: EpisodeSpec,
        cfg: SceneConfig,
        control_hz: float,
        debris: Debris | None = None,
        body: Body | None = None,
    ) -> None:
        if spec.task != "hold":
            raise ValueError(f"a closed-loop trial starts from a 'hold' spec (the start pose), got {spec.task!r}")
        frames_per_control = cfg.record_hz / control_hz
        if abs(frames_per_control - round(frames_per_control)) > 1e-9 or round(frames_per_control) < 1:
            raise ValueError(f"record_hz / control_hz must be a whole number, got {frames_per_control}")
        self.tool, self.spec, self.cfg = tool, spec, cfg
        self.frames_per_control = int(round(frames_per_control))
        self.client = _client()
        self.setup = _setup(self.client, tool, spec, cfg)  # builds the world at the start pose, hand sagged
        self.pad: PadModel = self.setup.pad
        self.grasp = rest_grasp(tool, spec)
        self.st = self.setup.st.copy()  # the coupling's hand state (mutable)
        self.rel = np.zeros(12)
        self.command = pose_matrix(self.setup.tgt_p[0], self.setup.tgt_r[0])
        self.debris_ids = self._add_debris(debris) if debris is not None else ()
        self.body_id = self._add_body(body) if body is not None else None
        self.log = FrameLog()
        self.time = 0.0
        self._record()

    # ------------------------------------------------------------------------------------------- world
    def _add_debris(self, d: Debris) -> tuple[int, ...]:
        c, half = self.client, 0.5 * d.size
        shape = c.createCollisionShape(p.GEOM_BOX, halfExtents=[half, half, half])
        ids = []
        for centre in d.centres:
            b = c.createMultiBody(d.mass, shape, basePosition=[float(x) for x in centre])
            # friction against the table (the table's own 1.0 multiplies): the debris' value decides
            c.changeDynamics(
                b,
                -1,
                lateralFriction=d.friction,
                spinningFriction=1e-4,
                rollingFriction=1e-5,
                restitution=0.0,
                collisionMargin=self.cfg.collision_margin,
            )
            ids.append(b)
        return tuple(ids)

    def _add_body(self, b: Body) -> int:
        c = self.client
        shape = c.createCollisionShape(p.GEOM_MESH, vertices=np.asarray(b.vertices, dtype=np.float64).tolist())
        body = c.createMultiBody(0.0, shape)  # vertices given in W: the body sits at the origin
        c.changeDynamics(body, -1, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0, restitution=1.0)
        return body

    @property
    def tool_body(self) -> int:
        return self.setup.world.tool

    def true_tool_pose(self) -> np.ndarray:
        """(4, 4) X_WT of the tool frame now (pybullet gives the COM frame)."""
        pos, quat = p.getBasePositionAndOrientation(self.tool_body, physicsClientId=self.client._client)
        x_wc = pose_matrix(np.asarray(pos), quat_to_matrix(np.asarray(quat)))
        return x_wc @ np.linalg.inv(self.setup.world.com_in_tool)

    def hand_pose(self) -> np.ndarray:
        """(4, 4) X_WG of the virtual hand now."""
        return pose_matrix(self.st[0:3].copy(), self.st[3:12].reshape(3, 3).copy())

    def table_force(self) -> np.ndarray:
        """(3,) the table's total contact force on the tool (normal and friction), W, from the last step."""
        return self.contact_force(self.setup.world.env_bodies[0])

    def contact_force(self, other: int) -> np.ndarray:
        """(3,) body `other`'s total contact force on the tool (normal and friction), W, from the last step."""
        f = np.zeros(3)
        for cp in p.getContactPoints(self.tool_body, other, physicsClientId=self.client._client):
            if cp[8] <= self.cfg.contact_distance:
                f += cp[9] * np.asarray(cp[7]) + cp[10] * np.asarray(cp[11]) + cp[12] * np.asarray(cp[13])
        return f

    def debris_centres(self) -> np.ndarray:
        cid = self.client._client
        return np.array(
            [p.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in self.debris_ids], dtype=np.float64
        ).reshape(-1, 3)

    # ------------------------------------------------------------------------------------------- stepping
    def _record(self) -> None:
        log = self.log
        log.t.append(self.time)
        hand = self.hand_pose()
        log.hand_pose.append(np.concatenate([hand[:3, 3], matrix_to_quat(hand[:3, :3])]))
        log.command_pose.append(np.concatenate([self.command[:3, 3], matrix_to_quat(self.command[:3, :3])]))
        tool = self.true_tool_pose()
        log.tool_pose.append(np.concatenate([tool[:3, 3], matrix_to_quat(tool[:3, :3])]))
        log.rel.append(self.rel.copy())
        log.force.append(self.table_force())
        log.debris.append(self.debris_centres())
        if self.body_id is not None:  # only where there is one: each read of the contacts costs a step's share
            log.body_force.append(self.contact_force(self.body_id))

    def step(self, delta: np.ndarray) -> None:
        """Move the commanded gripper pose by `delta` (6: world translation, world rotation vector) over one
        control period and step the physics through it; SimulationUnstable when the tool leaves the pads' range."""
        from physics import coupling

        delta = np.asarray(delta, dtype=np.float64)
        cfg, s = self.cfg, self.setup
        spf = cfg.steps_per_frame
        n = self.frames_per_control * spf
        period = n * cfg.dt
        start_p, start_r = self.command[:3, 3].copy(), self.command[:3, :3].copy()
        frac = (np.arange(n) + 1.0) / n  # target at the end of each internal step
        tgt_p = start_p + frac[:, None] * delta[:3]
        tgt_r = rotvec_to_matrix(frac[:, None] * delta[3:]) @ start_r  # world-frame rotation, applied on the left
        tgt_v = np.broadcast_to(delta[:3] / period, (n, 3))
        tgt_w = np.broadcast_to(delta[3:] / period, (n, 3))
        tg = coupling.pack_targets(tgt_p, tgt_v, tgt_r, tgt_w)
        get_pose, get_vel = p.getBasePositionAndOrientation, p.getBaseVelocity
        apply_f, apply_t, stepsim = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
        cid, body, world_frame = self.client._client, s.world.tool, p.WORLD_FRAME
        for f in range(self.frames_per_control):
            for i in range(f * spf, (f + 1) * spf):
                pose = get_pose(body, cid)
                force, torque = coupling.substep(pose, get_vel(body, cid), i, self.st, tg, s.mats, s.cst, self.rel)
                apply_f(body, -1, force, pose[0], world_frame, cid)
                apply_t(body, -1, torque, world_frame, cid)
                stepsim(cid)
            t_norm, r_norm = coupling.relative(get_pose(body, cid), get_vel(body, cid), self.st, s.cst, self.rel)
            self.time += spf * cfg.dt
            if f == self.frames_per_control - 1:
                self.command = pose_matrix(tgt_p[-1], tgt_r[-1])
            if not (t_norm <= cfg.max_delta_translation and r_norm <= cfg.max_delta_rotation):
                raise SimulationUnstable(f"closed loop: in-hand displacement {self.rel[:6]} at t = {self.time:.3f} s")
            self._record()

    # ------------------------------------------------------------------------------------------- read-outs
    def tool_point_world(self, points_tool: np.ndarray, pose: np.ndarray | None = None) -> np.ndarray:
        """Tool-frame points (N, 3) at the tool's true pose now (or at `pose`, 4x4)."""
        x = self.true_tool_pose() if pose is None else pose
        return points_tool @ x[:3, :3].T + x[:3, 3]

    def lowest_point(self) -> np.ndarray:
        """(3,) the tool's lowest hull vertex now, in W: its working edge for a leaning blade."""
        verts = np.concatenate([h.vertices for h in self.tool.hulls])
        w = self.tool_point_world(verts)
        return w[int(np.argmin(w[:, 2]))]
