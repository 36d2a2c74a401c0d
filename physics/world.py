"""A synthetic world's sensor and observation model, and its calibration protocol (docs/design.md 5.6).

The world runs the same simulator as the model; what makes it a stand-in for a real rig is here: the
sensor has effects the model lacks, a camera gain error and tracking noise, and the rig observes the
tool and the table imperfectly. No filters: the paper's post-processing is a model of simulated data,
a real camera delivers raw tracked markers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from physics.calibration import GRAVITY
from physics.effects import BUILTIN, EffectChain, EffectError, resolve
from physics.environment import draw_environment
from physics.force_labels import EpisodeContacts, episode_forces, touch_gated
from physics.labels import EpisodeGeometry, episode_probabilities
from physics.pads import PadModel
from physics.plausibility import assess
from physics.rig import PoseError, RigSensor, Scan, ScanModel, apply_rig_sensor, recorded_tool_pose, scan_tool
from physics.scene import EpisodeRecord, EpisodeSpec, SceneConfig, draw_episode, middle_pad, with_hover
from physics.sensor import FilterConfig, respond
from physics.sensor_state import SensorState, deformation_loads
from physics.session import concat_offsets, session_times
from physics.tools import CATEGORIES, ToolGeometry, ToolRequest, generate_tool
from schemas.measurement import CALIBRATION_FORMAT_VERSION, FORMAT_VERSION, SENSOR_LAYOUT
from schemas.world import WorldConfig


def world_effects(hidden: Sequence[Mapping[str, Any]], gain_error: float, sigma: float, dropout: float) -> EffectChain:
    """The world's sensor chain: its hidden effects, then the camera's gain error and tracking noise. A hidden
    `gain` (anisotropic, rotated) takes the gain error as a factor on its scales instead of a second link."""
    specs = [dict(e) for e in hidden]
    gains = [e for e in specs if e.get("name") == "gain"]
    if gains:
        p = dict(gains[0].get("params") or {})
        gains[0]["params"] = {**p, **{k: float(p.get(k, 1.0)) * gain_error for k in ("s_x", "s_y", "s_z")}}
        specs.remove(gains[0])
    else:
        gains = [{"name": "gain", "params": {"s_x": gain_error, "s_y": gain_error, "s_z": gain_error}}]
    specs.append(gains[0])
    specs.append({"name": "noise", "params": {"sigma": sigma, "dropout": dropout}})
    return resolve(specs, BUILTIN, where="world.hidden_effects")


def nominal_sensor_model(stiffness: float, normal_ratio: float) -> dict[str, float]:
    """The rig's nominal linear model, per marker, as a recording's attrs carry it."""
    pad = PadModel.from_overall(stiffness, 0.0, normal_ratio, 0.0, 0.0)
    return {"stiffness": stiffness, "normal_ratio": normal_ratio, "k_t": pad.k_t, "k_n": pad.k_n}


def measured_markers(
    state: SensorState, effects: EffectChain, rig: RigSensor = RigSensor(), rng: np.random.Generator | None = None
) -> np.ndarray:
    """What the world's camera reports for one episode: no paper's filters (see the module docstring), then
    the rig's own sensor errors (physics.rig; `rng` draws its tracking outliers)."""
    markers = respond(state, effects, FilterConfig.off())
    return apply_rig_sensor(markers, rig, rng) if rig.active else markers


def observe_points(points: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Tool points as the rig's point cloud sees them: isotropic Gaussian noise of std `sigma` (m)."""
    return points + rng.normal(0.0, sigma, size=points.shape) if sigma > 0 else points.copy()


def observe_table(table_z: float, sigma: float, rng: np.random.Generator) -> float:
    """The table height as measured once per episode, with a Gaussian error of std `sigma` (m)."""
    return float(table_z + rng.normal(0.0, sigma)) if sigma > 0 else float(table_z)


@dataclass(frozen=True)
class Protocol:
    """The reference-block calibration: weights stacked one by one, then taken off in reverse, once per
    gripper orientation (`orientations`: gravity's direction in G for each leg of the session)."""

    block_mass: float
    weights: tuple[float, ...]
    frames_per_level: int
    ramp_frames: int
    record_hz: float
    orientations: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, -1.0),)

    def load_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """Per frame of one leg: the mass on the block (kg) and loading (+1) / unloading (-1) / rest (0)."""
        levels = np.concatenate([[0.0], np.cumsum(self.weights)])
        path = np.concatenate([levels, levels[-2::-1]])
        mass, sign = [np.full(self.frames_per_level, path[0])], [np.zeros(self.frames_per_level)]
        for a, b in zip(path[:-1], path[1:], strict=True):
            ramp = a + (b - a) * np.arange(1, self.ramp_frames + 1) / self.ramp_frames
            mass += [ramp, np.full(self.frames_per_level, b)]
            sign += [np.full(self.ramp_frames, np.sign(b - a)), np.zeros(self.frames_per_level)]
        return np.maximum(np.concatenate(mass), 0.0), np.concatenate(sign).astype(np.int8)

    def session(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whole session's (load_mass, loading, pose_index): one leg per orientation, in order."""
        load, loading = self.load_profile()
        legs = len(self.orientations)
        return np.tile(load, legs), np.tile(loading, legs), np.repeat(np.arange(legs, dtype=np.int8), len(load))


def calibration_recording(
    protocol: Protocol, pad: PadModel, effects: EffectChain, rng: np.random.Generator, rig: RigSensor = RigSensor()
) -> dict[str, np.ndarray]:
    """Markers of a grasped block loaded with known weights (quasi-static: K delta = block + load weight).

    Each leg holds G in one orientation and the block's weights act along gravity's direction there, through
    G's origin (the hook hangs below the grasp centre), so each weight adds a pure force on the gripper;
    `applied_wrench` is the weights' share only — the block's own weight is the unloaded reference every rig
    zeroes out, one per leg (`pose_index`).
    """
    load, loading, leg = protocol.session()
    t = np.arange(len(load)) / protocol.record_hz
    down = np.asarray(protocol.orientations, dtype=np.float64)[leg]  # (F, 3) unit
    applied = np.zeros((len(load), 6))
    applied[:, :3] = GRAVITY * load[:, None] * down
    total = applied.copy()
    total[:, :3] += GRAVITY * protocol.block_mass * down
    delta = np.linalg.solve(pad.stiffness(), total.T).T
    loads = deformation_loads(pad, delta, np.gradient(delta, t, axis=0), np.ones(len(t), dtype=np.int8))
    state = SensorState.of_episode(t, t, loads, pad, rng)
    return {
        "t": t,
        "markers": measured_markers(state, effects, rig, rng),
        "applied_wrench": applied,
        "load_mass": load,
        "loading": loading,
        "pose_index": leg,
    }


# ---------------------------------------------------------------------------------------- a whole world
class WorldError(ValueError):
    """A world that cannot run as configured (no episodes, an unknown or out-of-bounds hidden effect)."""


@dataclass
class Recording:
    """Arrays and attrs of the three measurement artifacts, ready for the writer."""

    measured: dict[str, np.ndarray]
    measured_attrs: dict[str, Any]
    calibration: dict[str, np.ndarray]
    calibration_attrs: dict[str, Any]
    oracle: dict[str, np.ndarray] = field(default_factory=dict)
    #: a world's planned episodes it did not record (index in its plan → the implausibility reasons)
    left_out: dict[int, list[str]] = field(default_factory=dict)
    #: the planned episodes recorded from a redraw (index in its plan → redraws it took)
    redrawn: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class WorldServices:
    """What `build_world` asks of whoever runs it (the measure stage, through the engine): `map(fn, items,
    label=..., **kw)` gives fn(item, **kw) for every item in item order, maybe in parallel (fn and kw
    picklable); `rng(stream, index)` the generator of item `index` of a named random stream; `simulate`
    the episode simulator to map (the stage's, which names an episode that leaves the pad model's range)."""

    map: Callable[..., list[Any]]
    rng: Callable[[str, int], np.random.Generator]
    simulate: Callable[..., EpisodeRecord]


def _world_tools(world: WorldConfig, run: WorldServices) -> list[ToolGeometry]:
    tp = world.tool_params
    order = [c for c in CATEGORIES for _ in range(world.tools.get(c, 0))]
    requests = [
        ToolRequest(
            c,
            getattr(tp, c).model_dump(),
            getattr(tp.density, c),
            tp.grasp_fraction,
            tp.points,
            tp.dense_samples,
            run.rng("world-tools", i),
        )
        for i, c in enumerate(order)
    ]
    return run.map(generate_tool, requests, label="world tools")


def _world_plan(
    world: WorldConfig, tools: list[ToolGeometry], cfg: SceneConfig, run: WorldServices
) -> tuple[list[tuple[int, EpisodeSpec]], list[float], list[float]]:
    """The planned episodes (tool index, spec), each one's table height and hover clearance, in plan order."""
    plan: list[tuple[int, EpisodeSpec]] = []
    heights: list[float] = []
    hovers: list[float] = []
    for i, tool in enumerate(tools):
        eps = world.episodes.get(tool.category)
        for h in eps.heights if eps else ():
            for _ in range(eps.per_height):
                # the hover from a stream of its own: a world without hover keeps every other draw
                hover = 0.0 if eps.hover is None else float(run.rng("world-hover", len(plan)).uniform(*eps.hover))
                plan.append((i, _draw(tool, h, hover, run.rng("world-episodes", len(plan)), cfg)))
                heights.append(h)
                hovers.append(hover)
    return plan, heights, hovers


def _draw(tool: ToolGeometry, height: float, hover: float, rng: np.random.Generator, cfg: SceneConfig) -> EpisodeSpec:
    spec = draw_episode(tool.category, tool, draw_environment(tool.category, (height,), rng), rng, cfg)
    return with_hover(spec, tool, hover) if hover > 0.0 else spec


#: a trial the simulator jammed is redrawn (another start, the same tool and table) up to this many times, as a
#: rig's operator repeats a trial in which the tool turned in the hand
RETRIES = 3


def _simulate_plausible(
    plan: list[tuple[int, EpisodeSpec]],
    heights: list[float],
    hovers: list[float],
    tools: list[ToolGeometry],
    cfg: SceneConfig,
    run: WorldServices,
) -> tuple[list[tuple[int, EpisodeSpec]], list[EpisodeRecord], dict[int, list[str]], dict[int, int]]:
    """The plan's episodes simulated, each jammed one (physics.plausibility) redrawn from a stream of its own until
    one holds; returns the plan as recorded, its records, the planned episodes no redraw saved (→ reasons) and the
    ones a redraw saved (→ redraws it took)."""
    records = run.map(run.simulate, [(tools[i], s) for i, s in plan], label="world episodes", cfg=cfg)
    plan, left_out, redrawn = list(plan), {}, {}
    for e, r in enumerate(records):
        verdict, tries = assess(r.wrench, r.delta, r.pad), 0
        while verdict.implausible and tries < RETRIES:
            i = plan[e][0]
            # the trial repeated as planned (its table, its hover) from another start
            spec = _draw(tools[i], heights[e], hovers[e], run.rng("world-episodes-retry", e * RETRIES + tries), cfg)
            (records[e],) = run.map(run.simulate, [(tools[i], spec)], label="world episode redrawn", cfg=cfg)
            plan[e], tries = (i, spec), tries + 1
            verdict = assess(records[e].wrench, records[e].delta, records[e].pad)
        if verdict.implausible:
            left_out[e] = list(verdict.reasons)
        elif tries:
            redrawn[e] = tries
    keep = [e for e in range(len(plan)) if e not in left_out]
    return [plan[e] for e in keep], [records[e] for e in keep], left_out, redrawn


def _sense(
    item: tuple[EpisodeRecord, np.ndarray, np.random.Generator, np.random.Generator],
    effects: EffectChain,
    rig: RigSensor,
) -> np.ndarray:
    record, session_t, rng, rig_rng = item
    state = SensorState.of_episode(record.t, session_t, record.frame_arrays(), record.pad, rng)
    return measured_markers(state, effects, rig, rig_rng)


def oracle_labels(
    item: tuple[EpisodeGeometry, EpisodeContacts], prob: dict, force: dict
) -> tuple[np.ndarray, np.ndarray]:
    """The truth of one episode as the paper's real labels define contact: the soft SDF label of every point, in
    the frames where the tool touches (its real labels gate hovering frames out by the tactile signal; here the
    truth gates them), and the extrapolated true forces."""
    geo, contacts = item
    prob = touch_gated(episode_probabilities(geo, **prob)[0], contacts)
    return prob, episode_forces(geo, contacts, **force)[0]


def _measured(
    world: WorldConfig,
    tools: list[ToolGeometry],
    scans: list[Scan],
    plan: list[tuple[int, EpisodeSpec]],
    records: list[EpisodeRecord],
    session: list[np.ndarray],
    markers: list[np.ndarray],
    run: WorldServices,
) -> dict[str, np.ndarray]:
    """The measured group: the rig's clock, poses and markers, and its imperfect view of tools and table."""
    obs_rng = run.rng("world-observation", 0)
    points = [observe_points(s.points, world.observation.tool_point_noise, obs_rng) for s in scans]
    pose_error = PoseError(**world.rig.pose.model_dump())
    tool_pose = [
        recorded_tool_pose(r.t, r.hand_pose, r.tool_pose, pose_error, run.rng("world-rig-pose", e))
        for e, r in enumerate(records)
    ]
    table = [observe_table(s.environment.table_z, world.observation.table_height_error, obs_rng) for _, s in plan]
    frames = np.array([r.n_frames for r in records])
    ep_tool = np.array([i for i, _ in plan])
    return {
        "t": np.concatenate(session),
        "episode": np.repeat(np.arange(len(plan)), frames),
        "tool": np.repeat(ep_tool, frames),
        "hand_pose": np.concatenate([r.hand_pose for r in records]),
        "tool_pose": np.concatenate(tool_pose),
        "command_pose": np.concatenate([r.target_pose for r in records]),
        "markers": np.concatenate(markers),
        "table_z": np.repeat(table, frames),
        "frame_offsets": np.concatenate([[0], np.cumsum(frames)]),
        "episode_tool": ep_tool,
        "grasp_half_gap": np.array([r.pad.half_gap for r in records]),
        "tool_category": np.array([CATEGORIES.index(t.category) for t in tools]),
        "tool_points": np.stack(points),
        "tool_normals": np.stack([s.normals for s in scans]),
        "vertices": np.concatenate([t.vertices for t in tools]),
        "vertex_offsets": concat_offsets([np.array([0, len(t.vertices)]) for t in tools]),
        "faces": np.concatenate([t.faces for t in tools]),
        "face_offsets": concat_offsets([np.array([0, len(t.faces)]) for t in tools]),
    }


def _attrs(world: WorldConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """The attrs of the measured and the calibration group: format, sensor, rig, reference block."""
    sensor_model = nominal_sensor_model(world.sensor_model.stiffness, world.sensor_model.normal_ratio)
    # what a real rig's exporter would know of itself: never the world's description or its hidden effects
    rig = {"kind": "synthetic world", "world": world.name}
    measured = {
        "format_version": FORMAT_VERSION,
        "sensor_layout": SENSOR_LAYOUT,
        "sensor_model": sensor_model,
        "rig": rig,
        "category_names": list(CATEGORIES),
    }
    pr = world.calibration
    calibration = {
        "format_version": CALIBRATION_FORMAT_VERSION,
        "sensor_layout": SENSOR_LAYOUT,
        "sensor_model": sensor_model,
        "block": {**pr.model_dump(mode="json"), "mass": pr.block_mass, "grasp_half_gap": pr.block_half_gap},
    }
    return measured, calibration


def build_world(
    world: WorldConfig, cfg: SceneConfig, label_prob: dict, label_force: dict, run: WorldServices
) -> Recording:
    """Run a world end to end: tools, episodes, its sensor, observations, oracle labels, calibration.

    `cfg` is the world's own scene; label_prob and label_force the labelers' keyword arguments (the oracle is
    what the sim labels would say of the world's episodes)."""
    tools = _world_tools(world, run)
    scan = ScanModel(**world.rig.scan.model_dump())
    scans = [scan_tool(t, scan, run.rng("world-rig-scan", i)) for i, t in enumerate(tools)]
    rig_sensor = RigSensor(**world.rig.sensor.model_dump())
    plan, heights, hovers = _world_plan(world, tools, cfg, run)
    if not plan:
        raise WorldError(f"world {world.name}: no episodes (check its tools and episodes sections)")
    # an episode the simulator jammed (physics.plausibility) is no rig's physics: redrawn, or not recorded
    planned = len(plan)
    plan, records, left_out, redrawn = _simulate_plausible(plan, heights, hovers, tools, cfg, run)
    if not plan:
        raise WorldError(f"world {world.name}: all {planned} episodes implausible ({left_out}); check its scene")
    session = session_times(records, cfg.record_hz)
    try:
        effects = world_effects(
            [e.model_dump() for e in world.hidden_effects], world.gain_error, world.noise.sigma, world.noise.dropout
        )
    except EffectError as exc:
        raise WorldError(f"world {world.name}: {exc}") from None
    markers = run.map(
        _sense,
        [
            (r, st, run.rng("world-sensor", e), run.rng("world-rig-sensor", e))
            for e, (r, st) in enumerate(zip(records, session, strict=True))
        ],
        label="world sensor",
        effects=effects,
        rig=rig_sensor,
    )
    # the truth of the points the rig scanned, at the tool's true pose
    geos = [
        (
            EpisodeGeometry(scans[i].points, r.tool_pose, s.environment.to_vector()),
            EpisodeContacts(r.contact_offsets, r.contact_pos_world, r.contact_normal, r.contact_normal_force),
        )
        for (i, s), r in zip(plan, records, strict=True)
    ]
    oracle = run.map(oracle_labels, geos, label="world oracle", prob=label_prob, force=label_force)
    measured = _measured(world, tools, scans, plan, records, session, markers, run)
    pr = world.calibration
    protocol = Protocol(pr.block_mass, pr.weights, pr.frames_per_level, pr.ramp_frames, pr.record_hz, pr.orientations)
    calibration = calibration_recording(
        protocol, middle_pad(cfg.ranges, pr.block_half_gap), effects, run.rng("world-calibration", 0), rig_sensor
    )
    oracle_arrays = {
        "prob": np.concatenate([o[0] for o in oracle]),
        "force": np.concatenate([o[1] for o in oracle]),
        "wrench": np.concatenate([r.wrench for r in records]),
        # the observed points are the scanned points plus noise, in the same order: its labels are theirs
        "tool_part": np.stack([s.part for s in scans]).astype(np.int8),
    }
    measured_attrs, calibration_attrs = _attrs(world)
    return Recording(measured, measured_attrs, calibration, calibration_attrs, oracle_arrays, left_out, redrawn)
