"""The closed-loop scraping task (the paper's Task 1, Table III): push debris past a target line, keeping contact.

A scraper is held as in `simulate` (the world's pads, gains and grasp draws), leaning `tilt` with the handle
trailing the stroke, which runs along world +y. Debris (small boxes, docs/policy.md for their size, mass and
friction) sit in a lane of columns across the stroke ahead of the blade; the target line lies `line` beyond the
blade's starting edge. The table's height differs between trials and the rig measures it once with its error;
the edge starts at the same height in the world every trial (`start_height`, the robot's home), so how far to
descend is only in what the rig sees (a fixed action sequence keeps contact over about 4 cm of tables only).

Metrics from the world's true state (Table III; docs/policy.md):
- success (SR): the blade's edge reached the line, the table pressed on the tool in at least `contact_share` of
  the frames while the edge was in the stroke, and the tool never slipped in the grasp (a contact force beyond
  the pads' friction capacity, 2 mu preload, or an in-hand displacement out of the pad model's range);
- eff (Eff): the share of debris whose centre ended past the line;
- eff_norm (Eff Norm): min(1, eff / (blade width / the longest blade of the evaluated tools)) (the paper's
  appendix), computed over a set of trials by `eff_norm`.

The scripted expert sees privileged state (the true table height, the tool's true pose, the true contact
force) and regulates the normal force to `target_force` by integral action on the commanded height.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from physics.environment import Environment
from physics.labels import contact_probability
from physics.policy_env.scene import ClosedLoopScene, Debris
from physics.policy_env.sensing import RigView, markers_so_far, recorded_pose
from physics.rotations import quat_to_matrix
from physics.scene import EpisodeSpec, SceneConfig, SimulationUnstable, draw_episode, plan_trajectories
from physics.tools import ToolGeometry
from physics.world import observe_points, observe_table
from schemas.params.policy import MIN_CLEARANCE, ScrapeParams

_D = ScrapeParams()
ACTION_DIM = 6  # delta of the commanded gripper pose: world translation (m), world rotation vector (rad)


@dataclass(frozen=True)
class ScrapeConfig:
    """The task's physical constants and the expert's gains (defaults and bounds: schemas/params/policy.py,
    reasoning: docs/policy.md)."""

    control_hz: float = _D.control_hz
    steps: int = _D.steps
    tilt: float = _D.tilt
    centre_jitter: float = _D.centre_jitter
    start_height: float = _D.start_height
    debris_rows: int = _D.debris_rows
    debris_columns: int = _D.debris_columns
    debris_size: float = _D.debris_size
    debris_mass: float = _D.debris_mass
    debris_friction: float = _D.debris_friction
    lane_width: float = _D.lane_width
    debris_ahead: float = _D.debris_ahead
    row_spacing: float = _D.row_spacing
    line: float = _D.line
    contact_force: float = _D.contact_force
    contact_share: float = _D.contact_share
    grip_friction: float = _D.grip_friction
    target_force: float = _D.target_force
    speed: float = _D.speed
    descent: float = _D.descent
    force_gain: float = _D.force_gain
    edge_stiffness: float = _D.edge_stiffness
    max_press_step: float = _D.max_press_step
    overshoot: float = _D.overshoot
    lift: float = _D.lift


@dataclass(frozen=True)
class ScrapeTrial:
    """One trial's initial state: the tool, the scene spec ('hold' at the start), debris, what the rig sees."""

    tool_index: int
    spec: EpisodeSpec
    debris: Debris
    table_observed: float  # m, the rig's one measurement of the table height
    scan_points: np.ndarray  # (P, 3) the tool as the rig scanned it, tool frame, with the scan's noise
    seed: int  # of the trial's sensor streams (physics.policy_env.sensing)

    @property
    def table_z(self) -> float:
        return self.spec.environment.table_z


def edge_start(tool: ToolGeometry, spec: EpisodeSpec) -> np.ndarray:
    """(3,) the middle of the blade's edge at the start pose (where the 'hold' trajectory puts the tool): the mean
    of the hull vertices within a tenth of a millimetre of the lowest (a level edge has one at each corner)."""
    tool_traj, _ = plan_trajectories(tool, spec)
    verts = np.concatenate([h.vertices for h in tool.hulls]) @ tool_traj.rotations[0].T + tool_traj.positions[0]
    return verts[verts[:, 2] <= verts[:, 2].min() + 1e-4].mean(axis=0)


def table_plan(heights: tuple[float, ...], n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) the table heights of n trials: each of `heights` as often as n allows, in an order drawn from rng (a
    handful of trials still spans the range, which independent draws need not)."""
    return rng.permutation(np.resize(np.asarray(heights, dtype=np.float64), n))


def draw_trial(
    tool: ToolGeometry,
    tool_index: int,
    table_z: float,
    rng: np.random.Generator,
    cfg: SceneConfig,
    task: ScrapeConfig,
    view: RigView,
    scan_points: np.ndarray,
) -> ScrapeTrial:
    """A trial's initial state on a table at `table_z` from rng alone, in a fixed draw order (same rng state ->
    same trial)."""
    table_z = float(table_z)
    env = Environment(table_z=table_z)
    spec = draw_episode("scraper", tool, env, rng, cfg, task="hold")  # pads, gains, grasp offsets: the world's
    # across the stroke only: the lane and its line are a fixture, and nothing the rig shows says where they lie
    centre = (float(rng.uniform(-task.centre_jitter, task.centre_jitter)), 0.0)
    clearance = task.start_height - table_z  # the start is fixed in the world: the table's height is to be found
    if clearance < MIN_CLEARANCE:
        raise ValueError(
            f"table at {table_z} m: expected it at least {MIN_CLEARANCE} m below the start height {task.start_height} m"
        )
    spec = dataclasses.replace(
        spec, centre_xy=centre, heading=0.0, tilt=task.tilt, stroke_angle=0.0, approach_height=clearance
    )
    spec = dataclasses.replace(spec, duration=0.0)
    edge = edge_start(tool, spec)
    cols = np.linspace(-0.5 * task.lane_width, 0.5 * task.lane_width, task.debris_columns)
    rows = task.debris_ahead + task.row_spacing * np.arange(task.debris_rows)
    grid = np.stack(np.meshgrid(cols, rows, indexing="xy"), axis=-1).reshape(-1, 2)
    jitter = rng.uniform(-0.001, 0.001, size=grid.shape)  # a hand-placed row is never exact
    centres = np.column_stack(
        [
            edge[0] + grid[:, 0] + jitter[:, 0],
            edge[1] + grid[:, 1] + jitter[:, 1],
            np.full(len(grid), table_z + 0.5 * task.debris_size + 1e-4),
        ]
    )
    debris = Debris(centres, task.debris_size, task.debris_mass, task.debris_friction)
    observed = observe_table(table_z, view.table_height_error, rng)
    points = observe_points(scan_points, view.tool_point_noise, rng)
    return ScrapeTrial(tool_index, spec, debris, observed, points, int(rng.integers(2**31)))


# ---------------------------------------------------------------------------------------------- observations
@dataclass(frozen=True)
class Observation:
    """What the policy may see at a control step: the rig's view only (the privileged state is apart)."""

    t: float
    frame: int  # the newest frame's index in the trial's frame stream
    hand_pose: np.ndarray  # (7,) G in W from the joints
    command_pose: np.ndarray  # (7,) the last commanded G
    tool_pose: np.ndarray  # (7,) the tool pose the rig records (with its error)
    markers: np.ndarray  # (F, 2, 63, 3) the world camera's marker field of every frame so far, as reported then
    table_observed: float  # m


@dataclass(frozen=True)
class Privileged:
    """The world's truth at a control step: for the expert and the oracle, never for a policy."""

    table_z: float
    tool_pose: np.ndarray  # (4, 4) true X_WT
    force: np.ndarray  # (3,) true table force on the tool, W
    edge: np.ndarray  # (3,) the tool's lowest point, W
    body_force: np.ndarray | None = None  # (3,) a body's (peeling's carrot) true force on the tool, W, where one is


class TrialState(Protocol):
    """What the rig needs of a trial of any task: its sensor seed and the table, true and as measured."""

    @property
    def seed(self) -> int: ...

    @property
    def table_observed(self) -> float: ...

    @property
    def table_z(self) -> float: ...


class Rig:
    """The rig's stream over a trial: each frame's markers and recorded tool pose as reported when it arrived."""

    def __init__(self, trial: TrialState, view: RigView) -> None:
        self.trial, self.view = trial, view
        self.markers: list[np.ndarray] = []
        self.tool_pose: list[np.ndarray] = []

    def observe(self, scene: ClosedLoopScene) -> tuple[Observation, Privileged]:
        log, seen = scene.log, len(self.markers)
        t, hand, tool = log.stack("t"), log.stack("hand_pose"), log.stack("tool_pose")
        self.markers.extend(markers_so_far(t, log.stack("rel"), scene.pad, self.view, self.trial.seed)[seen:])
        self.tool_pose.extend(recorded_pose(t, hand, tool, self.view, self.trial.seed)[seen:])
        obs = Observation(
            float(t[-1]),
            len(t) - 1,
            hand[-1],
            log.command_pose[-1],
            self.tool_pose[-1],
            np.stack(self.markers),
            self.trial.table_observed,
        )
        body = log.body_force[-1] if log.body_force else None
        return obs, Privileged(self.trial.table_z, scene.true_tool_pose(), log.force[-1], scene.lowest_point(), body)


def press_step(target: float, force: float, gain: float, stiffness: float, max_step: float) -> float:
    """The experts' integral force control: the commanded height's correction (m) that removes `gain` of the
    normal force's error at the held tool's vertical `stiffness`, at most `max_step` either way."""
    return float(np.clip(-gain * (target - force) / stiffness, -max_step, max_step))


# ---------------------------------------------------------------------------------------------- the expert
class ScrapeExpert:
    """Descend, drag at `speed` regulating the true normal force, lift: a delta command per control step."""

    def __init__(self, task: ScrapeConfig, spec: EpisodeSpec, edge_start: np.ndarray) -> None:
        self.task, self.spec = task, spec
        self.line_y = float(edge_start[1] + task.line)
        self.phase = "descend"
        self.dt = 1.0 / task.control_hz

    def __call__(self, priv: Privileged) -> np.ndarray:
        k = self.task
        a = np.zeros(ACTION_DIM)
        fz = float(priv.force[2])
        height = float(priv.edge[2] - priv.table_z)
        if self.phase == "descend":
            if fz > k.contact_force:
                self.phase = "drag"
            else:  # fast while clear, the last millimetre slowly: touch softly, then the force loop takes over
                a[2] = -min(k.descent * self.dt, max(height - 0.001, 0.0) + 0.001)
                return a
        if self.phase == "drag":
            if priv.edge[1] >= self.line_y + k.overshoot:
                self.phase = "lift"
            else:
                a[1] = k.speed * self.dt
                # integral force control on the commanded height, at the held edge's vertical stiffness
                a[2] = press_step(k.target_force, fz, k.force_gain, k.edge_stiffness, k.max_press_step)
                return a
        if self.phase == "lift" and height < k.lift:
            a[2] = min(k.descent * self.dt, k.lift - height)
        return a


# ---------------------------------------------------------------------------------------------- a trial
@dataclass(frozen=True, kw_only=True)
class TrialRecord:
    """Every task's per-step and per-frame record of a trial, for demonstrations and plots (keyword fields: a
    task's outcome lists its own results first)."""

    steps: int
    step_frame: np.ndarray  # (S,) the frame each step's observation ended on
    command_pose: np.ndarray  # (S, 7) the commanded G each step observed
    actions: np.ndarray  # (S, 6) the actions taken
    t: np.ndarray  # (F,) per frame of the trial:
    hand_pose: np.ndarray  # (F, 7) the joints' G
    tool_pose: np.ndarray  # (F, 7) as the rig recorded it
    markers: np.ndarray  # (F, 2, 63, 3) as the world camera reported them
    true_tool_pose: np.ndarray  # (F, 7)
    edge_path: np.ndarray  # (F, 3) the tool's working end (the task says which point)
    force_path: np.ndarray  # (F, 3) the true force of the task's surface on the tool, W


@dataclass(frozen=True)
class ScrapeOutcome(TrialRecord):
    """A trial's result (Table III per trial) and its record (edge_path: the lowest point of the tool; force_path:
    the table's)."""

    success: bool
    reached: bool
    slipped: bool
    contact_share: float
    eff: float
    blade_width: float


Policy = Callable[[Observation, Privileged], np.ndarray]


@dataclass(frozen=True)
class Loop:
    """What a closed-loop trial's control loop recorded: per step the observed frame, command and action, and why
    it ended early (None: it ran every step)."""

    frames: list[int]
    commands: list[np.ndarray]
    actions: list[np.ndarray]
    ended: str | None  # "slip" (the grasp's friction or the pads' range), or the task's own reason


def drive(
    scene: ClosedLoopScene, rig: Rig, act: Policy, steps: int, stop: Callable[[ClosedLoopScene], str | None]
) -> Loop:
    """Observe, act, step, `steps` times or until the step leaves the pads' range (a slip) or `stop` names a
    reason to end after a step; then observe once more, so the last step's frames are in the record."""
    frames, commands, actions = [], [], []
    ended = None
    for _ in range(steps):
        obs, priv = rig.observe(scene)
        a = np.asarray(act(obs, priv), dtype=np.float64)
        frames.append(obs.frame)
        commands.append(obs.command_pose)
        actions.append(a)
        try:
            scene.step(a)
        except SimulationUnstable:
            ended = "slip"
            break
        ended = stop(scene)
        if ended is not None:
            break
    rig.observe(scene)
    return Loop(frames, commands, actions, ended)


def record_of(scene: ClosedLoopScene, rig: Rig, loop: Loop) -> dict[str, np.ndarray]:
    """The record every task's outcome carries (TrialRecord's fields but the task's edge_path and force_path)."""
    log = scene.log
    return {
        "steps": len(loop.actions),
        "step_frame": np.asarray(loop.frames, dtype=np.int64),
        "command_pose": np.asarray(loop.commands).reshape(-1, 7),
        "actions": np.asarray(loop.actions).reshape(-1, ACTION_DIM),
        "t": log.stack("t"),
        "hand_pose": log.stack("hand_pose"),
        "tool_pose": np.stack(rig.tool_pose),
        "markers": np.stack(rig.markers),
        "true_tool_pose": log.stack("tool_pose"),
    }


def slip_check(limit: float, force: Callable[[ClosedLoopScene], np.ndarray]) -> Callable[[ClosedLoopScene], str | None]:
    """A stop that ends the trial as a slip once the contact force (`force` of the scene's newest frame) exceeds
    the grasp's friction capacity `limit`."""
    return lambda scene: "slip" if np.linalg.norm(force(scene)) > limit else None


def run_trial(
    tool: ToolGeometry,
    trial: ScrapeTrial,
    cfg: SceneConfig,
    task: ScrapeConfig,
    view: RigView,
    policy: Policy | None = None,
) -> ScrapeOutcome:
    """Run a trial in closed loop: observe, act, step; the expert when no policy is given.

    A policy is called with the observation and the privileged state and must only read the first (the
    expert reads the second); it returns the next delta command (6,)."""
    scene = ClosedLoopScene(tool, trial.spec, cfg, task.control_hz, trial.debris)
    rig = Rig(trial, view)
    edge0 = scene.lowest_point()
    expert = ScrapeExpert(task, trial.spec, edge0)
    slip_force = 2.0 * task.grip_friction * trial.spec.preload
    loop = drive(
        scene, rig, policy or (lambda obs, priv: expert(priv)), task.steps, slip_check(slip_force, _table_force)
    )
    return _outcome(scene, rig, tool, trial, task, edge0, loop)


def _table_force(scene: ClosedLoopScene) -> np.ndarray:
    return scene.log.force[-1]


def _outcome(
    scene: ClosedLoopScene,
    rig: Rig,
    tool: ToolGeometry,
    trial: ScrapeTrial,
    task: ScrapeConfig,
    edge0: np.ndarray,
    loop: Loop,
) -> ScrapeOutcome:
    log = scene.log
    record = record_of(scene, rig, loop)
    edge = lowest_points(tool, record["true_tool_pose"])
    force = log.stack("force")
    line_y = float(edge0[1] + task.line)
    # the stroke: from the edge's first tenth of the way to the line until it first reaches it (not the lift)
    past = np.maximum.accumulate(edge[:, 1])
    stroke = (past >= edge0[1] + 0.1 * task.line) & (np.concatenate([[-np.inf], past[:-1]]) < line_y)
    touching = force[:, 2] > task.contact_force
    share = float(touching[stroke].mean()) if stroke.any() else 0.0
    reached = bool(edge[:, 1].max() >= line_y)
    debris = scene.debris_centres()
    eff = float(np.mean(debris[:, 1] > line_y)) if len(debris) else 0.0
    slipped = loop.ended == "slip"
    success = reached and not slipped and share >= task.contact_share
    return ScrapeOutcome(
        success,
        reached,
        slipped,
        share,
        eff,
        float(tool.dims["blade_width"]),
        edge_path=edge,
        force_path=force,
        **record,
    )


def lowest_points(tool: ToolGeometry, poses: np.ndarray) -> np.ndarray:
    """(F, 3) the tool's lowest hull vertex in W at each of the poses (F, 7): its working end (edge, tip)."""
    verts = np.concatenate([h.vertices for h in tool.hulls])
    world = np.einsum("fij,vj->fvi", quat_to_matrix(poses[:, 3:]), verts) + poses[:, None, :3]
    return world[np.arange(len(world)), np.argmin(world[:, :, 2], axis=1)]


def eff_norm(eff: np.ndarray, blade_width: np.ndarray, longest: float | None = None) -> np.ndarray:
    """The paper's blade-length-normalised efficiency: min(1, Eff / (L_blade / L_max)) over a set of trials, L_max
    the longest blade of the set (or `longest`, the longest of all the tools evaluated)."""
    eff, width = np.asarray(eff, dtype=np.float64), np.asarray(blade_width, dtype=np.float64)
    if not len(width):
        return np.zeros(0)
    return np.minimum(1.0, eff / (width / (width.max() if longest is None else longest)))


def scripted_policy(deltas: np.ndarray) -> Policy:
    """A policy that replays fixed deltas whatever it sees (zeros once they run out): the tests' known answers
    and the blind baseline."""
    queue = list(np.asarray(deltas, dtype=np.float64))

    def act(obs: Observation, priv: Privileged) -> np.ndarray:
        return queue.pop(0) if queue else np.zeros(ACTION_DIM)

    return act


def oracle_contact(
    points_tool: np.ndarray, true_pose: np.ndarray, table_z: float, force: np.ndarray, k: float, half_gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """The world's contact field at a step, for the oracle-cf ceiling: each scanned point's contact probability
    from its true signed distance to the table plane (the sim labels' shape, physics.labels), and the table's
    true total force on the tool shared among the points by that probability."""
    world = points_tool @ quat_to_matrix(true_pose[3:]).T + true_pose[:3]
    prob = contact_probability(world[:, 2] - table_z, k=k, half_gap=half_gap)
    share = prob / prob.sum() if prob.sum() > 1e-9 else np.zeros_like(prob)
    return prob, share[:, None] * np.asarray(force)[None, :]
