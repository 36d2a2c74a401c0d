"""A small valid recording in the import format, built from numpy arrays (as docs/measurement-format.md
shows), and helpers to write it with one thing changed: the base of the malformed-recording corpus."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import zarr

from physics.world import Recording
from schemas.measurement import CALIBRATION, MEASURED, SENSOR_LAYOUT

DIMS = {**{k: v.dims for k, v in MEASURED.arrays.items()}}
CAL_DIMS = {k: v.dims for k, v in CALIBRATION.arrays.items()}
MODEL = {"k_t": 11.5, "k_n": 46.0}


@dataclass
class Rec(Recording):
    """A recording as the stage holds it, plus `dims`: dimension_names to write instead ("group.array" →
    names, None: write none)."""

    dims: dict[str, tuple[str, ...] | None] = field(default_factory=dict)

    def copy(self) -> Rec:
        return replace(
            self,
            measured={k: v.copy() for k, v in self.measured.items()},
            measured_attrs=json.loads(json.dumps(self.measured_attrs)),
            calibration={k: v.copy() for k, v in self.calibration.items()},
            calibration_attrs=json.loads(json.dumps(self.calibration_attrs)),
            dims=dict(self.dims),
        )


def _pose(frames: int, z: float) -> np.ndarray:
    return np.tile([0.0, 0.0, z, 0.0, 0.0, 0.0, 1.0], (frames, 1))


def make_recording(episode_frames: Sequence[int] = (20, 20), tools: int = 2, mesh: bool = True, seed: int = 0) -> Rec:
    """Episodes of the given lengths (0 allowed), alternating tools; a tool lowered onto the table at z = 0."""
    rng = np.random.default_rng(seed)
    frames = int(sum(episode_frames))
    off = np.concatenate([[0], np.cumsum(episode_frames)]).astype(np.int64)
    n_ep = len(episode_frames)
    ep_tool = (np.arange(n_ep) % tools).astype(np.int32)
    episode = np.repeat(np.arange(n_ep, dtype=np.int32), episode_frames)
    # each episode: the hand goes down from 5 cm to 1 cm above the table, the markers press in as it does
    phase = np.concatenate([np.linspace(0, 1, n) for n in episode_frames]) if frames else np.zeros(0)
    z = 0.05 - 0.04 * phase
    hand = _pose(frames, 0.0)
    hand[:, 2] = z
    markers = rng.normal(0, 1e-6, (frames, 2, 63, 3))
    markers[..., 2] += (1e-4 * np.clip(phase - 0.5, 0, None))[:, None, None]
    points = rng.uniform(-0.01, 0.01, (tools, 64, 3))
    points[..., 2] -= 0.02
    normals = points / np.linalg.norm(points, axis=-1, keepdims=True)
    m = {
        "t": np.arange(frames) / 30.0,
        "episode": episode,
        "tool": ep_tool[episode] if frames else np.zeros(0, np.int32),
        "hand_pose": hand,
        "tool_pose": hand.copy(),
        "command_pose": hand.copy(),
        "markers": markers.astype(np.float32),
        "table_z": np.zeros(frames),
        "frame_offsets": off,
        "episode_tool": ep_tool,
        "grasp_half_gap": np.full(n_ep, 0.005),
        "tool_category": (np.arange(tools) % 3).astype(np.int8),
        "tool_points": points.astype(np.float32),
        "tool_normals": normals.astype(np.float32),
    }
    if mesh:
        verts = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], dtype=np.float64)
        faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]], dtype=np.int32)
        m["vertices"] = np.concatenate([verts] * tools)
        m["vertex_offsets"] = np.arange(tools + 1, dtype=np.int64) * 4
        m["faces"] = np.concatenate([faces] * tools)
        m["face_offsets"] = np.arange(tools + 1, dtype=np.int64) * 4
    layout = {k: SENSOR_LAYOUT[k] for k in ("pads", "rows", "cols", "pitch_m", "channels")}
    m_attrs = {
        "format_version": 1,
        "sensor_layout": layout,
        "sensor_model": dict(MODEL),
        "rig": {"robot": "Franka", "sensor": "GelSight Mini"},
        "category_names": ["scraper", "crayon", "peeler"],
    }
    load = np.repeat([0.0, 0.1, 0.2, 0.1, 0.0], 8)
    n_cal = len(load)
    wrench = np.zeros((n_cal, 6))
    wrench[:, 2] = -9.81 * load
    # the markers of the nominal linear sensor holding the block and the weights (the sign calibrate expects)
    from physics.pads import PadModel

    pad = PadModel.nominal(MODEL["k_t"], MODEL["k_n"], 0.01)
    total = wrench.copy()
    total[:, 2] -= 0.1 * 9.81
    pressure, traction = pad.marker_loads(np.linalg.solve(pad.stiffness(), total.T).T)
    cal_markers = pad.markers_from_loads(pressure, traction) + rng.normal(0, 1e-7, (n_cal, 2, 63, 3))
    c = {
        "t": np.arange(n_cal) / 30.0,
        "markers": cal_markers.astype(np.float32),
        "applied_wrench": wrench,
        "load_mass": load,
        "loading": np.zeros(n_cal, dtype=np.int8),
    }
    c_attrs = {
        "format_version": 1,
        "sensor_layout": layout,
        "sensor_model": dict(MODEL),
        "block": {"mass": 0.1, "grasp_half_gap": 0.01},
    }
    return Rec(m, m_attrs, c, c_attrs)


def _put(group: zarr.Group, name: str, values: np.ndarray, dims: tuple[str, ...] | None) -> None:
    # every chunk, as the format asks (a chunk of fill values only would be left out and refused)
    a = group.create_array(
        name, shape=values.shape, dtype=values.dtype, dimension_names=dims, config={"write_empty_chunks": True}
    )
    if values.size:
        a[...] = values


def write_recording(rec: Rec, directory: Path, manifest: bool = False) -> Path:
    """The recording as DIR/measured.zarr + DIR/calibration.zarr (+ manifest.json as export writes it)."""
    for name, arrays, attrs, dims in (
        ("measured", rec.measured, rec.measured_attrs, DIMS),
        ("calibration", rec.calibration, rec.calibration_attrs, CAL_DIMS),
    ):
        g = zarr.open_group(str(directory / f"{name}.zarr"), mode="w", zarr_format=3)
        for k, v in arrays.items():
            d = rec.dims.get(f"{name}.{k}", dims.get(k, tuple(f"d{i}" for i in range(v.ndim))))
            if d is not None and len(d) != v.ndim:
                d = tuple(f"d{i}" for i in range(v.ndim))
            _put(g, k, v, d)
        g.attrs.update(attrs)
    if manifest:
        from stages.recording import write_manifest

        write_manifest(directory)
    return directory
