"""A synthetic world's sensor and observation model, and its calibration protocol (DESIGN 5.6).

The world runs the same simulator as the model; what makes it a stand-in for a real rig is here: the
sensor has effects the model lacks, a camera gain error and tracking noise, and the rig observes the
tool and the table imperfectly. No filters: the seed's post-processing is a model of simulated data,
a real camera delivers raw tracked markers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from physics.calibration import GRAVITY
from physics.effects import BUILTIN, resolve
from physics.pads import PadModel
from physics.sensor import FilterConfig, SensorState, respond

def world_effects(hidden: Sequence[Mapping[str, Any]], gain_error: float, sigma: float, dropout: float) -> list:
    """The world's sensor chain: its hidden effects, then the camera's gain error and tracking noise."""
    specs = [dict(e) for e in hidden]
    specs.append({"name": "gain", "params": {"s_x": gain_error, "s_y": gain_error, "s_z": gain_error}})
    specs.append({"name": "noise", "params": {"sigma": sigma, "dropout": dropout}})
    return resolve(specs, BUILTIN, where="world.hidden_effects")


def nominal_sensor_model(stiffness: float, normal_ratio: float) -> dict[str, float]:
    """The rig's nominal linear model, per marker, as a recording's attrs carry it."""
    pad = PadModel.from_overall(stiffness, 0.0, normal_ratio, 0.0, 0.0)
    return {"stiffness": stiffness, "normal_ratio": normal_ratio, "k_t": pad.k_t, "k_n": pad.k_n}


def calibration_pad(ranges: Any, half_gap: float) -> PadModel:
    """The world's true pads while holding the reference block: the middle of its scene's ranges."""
    mid = {name: float(np.mean(getattr(ranges, name))) for name in ("pad_stiffness", "pad_damping", "normal_ratio", "preload")}
    return PadModel.from_overall(mid["pad_stiffness"], mid["pad_damping"], mid["normal_ratio"], mid["preload"], half_gap)


def measured_markers(state: SensorState, effects: list) -> np.ndarray:
    """What the world's camera reports for one episode: no seed filters (see the module docstring)."""
    return respond(state, effects, FilterConfig.off())


def observe_points(points: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Tool points as the rig's point cloud sees them: isotropic Gaussian noise of std `sigma` (m)."""
    return points + rng.normal(0.0, sigma, size=points.shape) if sigma > 0 else points.copy()


def observe_table(table_z: float, sigma: float, rng: np.random.Generator) -> float:
    """The table height as measured once per episode, with a Gaussian error of std `sigma` (m)."""
    return float(table_z + rng.normal(0.0, sigma)) if sigma > 0 else float(table_z)


@dataclass(frozen=True)
class Protocol:
    """The reference-block calibration: weights stacked one by one, then taken off in reverse."""

    block_mass: float
    weights: tuple[float, ...]
    frames_per_level: int
    ramp_frames: int
    record_hz: float

    def load_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """Per frame: the mass on the block (kg) and loading (+1) / unloading (-1) / rest (0)."""
        levels = np.concatenate([[0.0], np.cumsum(self.weights)])
        path = np.concatenate([levels, levels[-2::-1]])
        mass, sign = [np.full(self.frames_per_level, path[0])], [np.zeros(self.frames_per_level)]
        for a, b in zip(path[:-1], path[1:], strict=True):
            ramp = a + (b - a) * np.arange(1, self.ramp_frames + 1) / self.ramp_frames
            mass += [ramp, np.full(self.frames_per_level, b)]
            sign += [np.full(self.ramp_frames, np.sign(b - a)), np.zeros(self.frames_per_level)]
        return np.maximum(np.concatenate(mass), 0.0), np.concatenate(sign).astype(np.int8)


def calibration_recording(
    protocol: Protocol, pad: PadModel, effects: list, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Markers of a grasped block loaded with known weights (quasi-static: K delta = block + load weight).

    G is held level (z up) and the block hangs below it, so each weight adds a pure downward force on
    the gripper; `applied_wrench` is the weights' share only — the block's own weight is the unloaded
    reference every rig zeroes out.
    """
    load, loading = protocol.load_profile()
    t = np.arange(len(load)) / protocol.record_hz
    applied = np.zeros((len(load), 6))
    applied[:, 2] = -load * GRAVITY
    total = applied.copy()
    total[:, 2] -= protocol.block_mass * GRAVITY
    delta = np.linalg.solve(pad.stiffness(), total.T).T
    pressure, traction = pad.marker_loads(delta)
    state = SensorState(
        t=t,
        session_time=t,
        pressure=pressure,
        traction=traction,
        slip_velocity=pad.slip_velocity(np.gradient(delta, t, axis=0)),
        phase=np.ones(len(t), dtype=np.int8),
        pad=pad,
        rng=rng,
    )
    return {"t": t, "markers": measured_markers(state, effects), "applied_wrench": applied, "load_mass": load, "loading": loading}
