"""What a measurement world's rig reports of a closed-loop trial, step by step: its gel and camera (hidden effects,
gain error, tracking noise, the rig's own sensor errors), its recorded tool pose (pose error and unrecorded slip),
its scan of the tool and its one measurement of the table height.

The same functions physics.world uses for a recorded episode (measured_markers, recorded_tool_pose,
observe_table, observe_points), applied at every control step to the frames recorded so far, of which the
policy reads the newest: the world runs no filters, and its rate effects differentiate one-sided at the newest
frame, so what it reports there uses no future frame. Every stochastic draw comes from generators re-made from
the trial's seed at each call: a trial is deterministic for its seed (the noise of an older frame may differ
between calls; a rig's camera noise is fresh per frame anyway, and the policy reads each frame once).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics.effects import EffectChain
from physics.pads import PadModel
from physics.rig import PoseError, RigSensor
from physics.rig import recorded_tool_pose as _recorded_tool_pose
from physics.sensor_state import SensorState, deformation_loads
from physics.world import measured_markers, world_effects
from schemas.world import WorldConfig


@dataclass(frozen=True)
class RigView:
    """A world's sensor and rig, as a closed-loop trial sees them (physics.world builds the same from a world)."""

    effects: EffectChain = ()
    rig_sensor: RigSensor = RigSensor()
    pose_error: PoseError = PoseError()
    table_height_error: float = 0.0  # m, std of the one table measurement per trial
    tool_point_noise: float = 0.0  # m, std of the scan's points


def _streams(seed: int) -> tuple[np.random.Generator, ...]:
    """The trial's sensor, rig-sensor and rig-pose generators, always the same for a seed."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))


def markers_so_far(t: np.ndarray, rel: np.ndarray, pad: PadModel, view: RigView, seed: int) -> np.ndarray:
    """(F, 2, 63, 3) the world camera's marker field for the frames so far (t (F,), rel (F, 12): delta, rate)."""
    sensor_rng, rig_rng, _ = _streams(seed)
    loads = deformation_loads(pad, rel[:, :6], rel[:, 6:], np.ones(len(t), dtype=np.int8))
    state = SensorState.of_episode(t, t, loads, pad, sensor_rng)
    return measured_markers(state, view.effects, view.rig_sensor, rig_rng)


def recorded_pose(t: np.ndarray, hand_pose: np.ndarray, tool_pose: np.ndarray, view: RigView, seed: int) -> np.ndarray:
    """(F, 7) the tool pose the rig records for the frames so far (one error draw per trial)."""
    return _recorded_tool_pose(t, hand_pose, tool_pose, view.pose_error, _streams(seed)[2])


def rig_view(world: WorldConfig) -> RigView:
    """A measurement world's sensor and rig, as physics.world.build_world applies them to its episodes."""
    effects = world_effects(
        [e.model_dump() for e in world.hidden_effects], world.gain_error, world.noise.sigma, world.noise.dropout
    )
    return RigView(
        effects,
        RigSensor(**world.rig.sensor.model_dump()),
        PoseError(**world.rig.pose.model_dump()),
        world.observation.table_height_error,
        world.observation.tool_point_noise,
    )
