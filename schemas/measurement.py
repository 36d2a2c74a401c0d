"""The measurement format (DESIGN §6): what a real Franka + GelSight Mini rig records, in SI units.

A recording directory holds two zarr v3 groups: `measured.zarr` (the episodes) and `calibration.zarr`
(the reference-block loading protocol). Both the `import` and the `world` sources write exactly these.
`check_measured` / `check_calibration` hold the semantic rules that array specs cannot express
(monotonic time, unit quaternions, index ranges); they raise MeasurementError naming the array.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from schemas.artifacts import ArraySpec, ArtifactSpec, RaggedSpec, offsets_dim

FORMAT_VERSION = 1
SENSOR_LAYOUT = {
    "pads": 2,
    "rows": 7,
    "cols": 9,
    "pitch_m": 0.002,
    "marker_order": "row-major: index = row * 9 + col; rows along the pad's e2 axis, cols along e1",
    "channels": ["u_x", "u_y", "e"],
    "frames": "pad 0 at +y of the gripper frame G, pad 1 at -y; e1, e2 in the pad plane, e the indentation depth",
}
QUAT_TOLERANCE = 1e-3


class MeasurementError(ValueError):
    """A recording breaks the format; the message names the array, the expected and the found value."""


def _f(dims: tuple[str, ...], dtype: str, units: str, description: str = "", **kw: object) -> ArraySpec:
    return ArraySpec(dims=dims, dtype=dtype, units=units, description=description, finite=True, **kw)  # type: ignore[arg-type]


MEASURED = ArtifactSpec(
    name="measured",
    version=FORMAT_VERSION,
    description="Episodes recorded on the rig: poses, markers, table height; tools as point clouds",
    sizes={"pose": 7, "sensor": 2, "marker": 63, "channel": 3, "xyz": 3, "corner": 3},
    arrays={
        "t": _f(("frame",), "float64", "s", "since the start of the session; strictly increasing", bounds=(0.0, 1e5)),
        "episode": _f(("frame",), "int32", "index"),
        "tool": _f(("frame",), "int32", "index", "index into the per-tool arrays"),
        "hand_pose": _f(("frame", "pose"), "float64", "m | quaternion xyzw", bounds=(-10.0, 10.0), description="gripper frame G in the world"),
        "tool_pose": _f(("frame", "pose"), "float64", "m | quaternion xyzw", bounds=(-10.0, 10.0), description="tool frame in the world"),
        "command_pose": _f(("frame", "pose"), "float64", "m | quaternion xyzw", bounds=(-10.0, 10.0), description="commanded hand pose (trajectory)"),
        "markers": _f(("frame", "sensor", "marker", "channel"), "float32", "m", "u_x, u_y, e per marker",
                      bounds=(-0.05, 0.05)),
        "table_z": _f(("frame",), "float64", "m", "measured table-top height", bounds=(-1.0, 2.0)),
        "frame_offsets": _f((offsets_dim("episode"),), "int64", "index", "frames of each episode"),
        "episode_tool": _f(("episode",), "int32", "index"),
        "grasp_half_gap": _f(("episode",), "float64", "m", "half the gripper opening", bounds=(0.0, 0.05)),
        "tool_category": _f(("tool",), "int8", "index", "index into attrs category_names"),
        "tool_points": _f(("tool", "point", "xyz"), "float32", "m", "observed surface points, tool frame", bounds=(-1.0, 1.0)),
        "tool_normals": _f(("tool", "point", "xyz"), "float32", "1", "outward unit normals", bounds=(-1.0, 1.0)),
        "vertices": _f(("vertex", "xyz"), "float64", "m", "optional tool mesh, tool frame"),
        "vertex_offsets": _f((offsets_dim("tool"),), "int64", "index"),
        "faces": _f(("face", "corner"), "int32", "index", "local to the tool's vertex block"),
        "face_offsets": _f((offsets_dim("tool"),), "int64", "index"),
    },
    ragged=(
        RaggedSpec(offsets="frame_offsets", over="episode", data=("t",)),
        RaggedSpec(offsets="vertex_offsets", over="tool", data=("vertices",)),
        RaggedSpec(offsets="face_offsets", over="tool", data=("faces",)),
    ),
    optional=("vertices", "vertex_offsets", "faces", "face_offsets"),
    attrs=("format_version", "sensor_layout", "sensor_model", "rig", "category_names"),
)

CALIBRATION = ArtifactSpec(
    name="calibration",
    version=FORMAT_VERSION,
    description="Reference block grasped and loaded with known weights, unloaded again",
    sizes={"sensor": 2, "marker": 63, "channel": 3, "dof": 6},
    arrays={
        "t": _f(("frame",), "float64", "s"),
        "markers": _f(("frame", "sensor", "marker", "channel"), "float32", "m", bounds=(-0.05, 0.05)),
        "applied_wrench": _f(("frame", "dof"), "float64", "N | N m",
                             "known wrench of the weights on the gripper, in G (the grasp-wrench convention)"),
        "load_mass": _f(("frame",), "float64", "kg", "mass on the block", bounds=(0.0, 100.0)),
        "loading": _f(("frame",), "int8", "index", "1 while loading, -1 while unloading, 0 at rest", bounds=(-1, 1)),
    },
    attrs=("format_version", "sensor_layout", "sensor_model", "block"),
)


def _quat_norm_check(name: str, poses: np.ndarray) -> None:
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_TOLERANCE)
    if bad.size:
        raise MeasurementError(
            f"measured.{name}: expected unit quaternions (|q| within {QUAT_TOLERANCE} of 1), "
            f"found |q| = {norms[bad[0]]:.6g} at frame {int(bad[0])} ({bad.size} frames)"
        )


def check_measured(get: Callable[[str], np.ndarray]) -> None:
    """Semantic rules of measured.zarr over arrays already checked for dims, dtype, sizes and finiteness."""
    t = get("t")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise MeasurementError(f"measured.t: expected strictly increasing times, found t[{i + 1}] = {t[i + 1]} after t[{i}] = {t[i]}")
    for name in ("hand_pose", "tool_pose", "command_pose"):
        _quat_norm_check(name, get(name))
    off, episode = get("frame_offsets"), get("episode")
    expected = np.repeat(np.arange(len(off) - 1), np.diff(off))
    if not np.array_equal(episode, expected):
        i = int(np.flatnonzero(episode != expected)[0])
        raise MeasurementError(f"measured.episode: expected episode {expected[i]} at frame {i} (from frame_offsets), found {episode[i]}")
    n_tools = len(get("tool_category"))
    for name, idx in (("tool", get("tool")), ("episode_tool", get("episode_tool"))):
        if idx.size and (idx.min() < 0 or idx.max() >= n_tools):
            raise MeasurementError(f"measured.{name}: expected tool indices in [0, {n_tools - 1}], found [{idx.min()}, {idx.max()}]")
    if not np.array_equal(get("tool"), np.repeat(get("episode_tool"), np.diff(off))):
        raise MeasurementError("measured.tool: expected each frame's tool to be its episode's episode_tool")
    norms = np.linalg.norm(get("tool_normals"), axis=-1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise MeasurementError(f"measured.tool_normals: expected unit vectors, found norms in [{norms.min():.4g}, {norms.max():.4g}]")


def check_attrs(group: str, attrs: dict, required: dict[str, tuple[str, ...]]) -> None:
    """Attributes the pipeline reads (e.g. sensor_model.k_t) must be there, with numbers."""
    for key, fields in required.items():
        value = attrs.get(key)
        if not isinstance(value, dict):
            raise MeasurementError(f"{group}.attrs.{key}: expected a mapping with {', '.join(fields)}, found {value!r}")
        for f in fields:
            if not isinstance(value.get(f), int | float) or isinstance(value.get(f), bool) or not value.get(f) > 0:
                raise MeasurementError(f"{group}.attrs.{key}.{f}: expected a positive number, found {value.get(f)!r}")


MEASURED_ATTRS = {"sensor_model": ("k_t", "k_n")}
CALIBRATION_ATTRS = {"sensor_model": ("k_t", "k_n"), "block": ("mass", "grasp_half_gap")}


def check_calibration(get: Callable[[str], np.ndarray]) -> None:
    t = get("t")
    if np.any(np.diff(t) <= 0):
        raise MeasurementError("calibration.t: expected strictly increasing times")
    if np.ptp(get("load_mass")) <= 0:
        raise MeasurementError("calibration.load_mass: expected at least two distinct loads, found one")
