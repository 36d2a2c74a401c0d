"""The measurement format (docs/measurement-format.md): what a real Franka + GelSight Mini rig records, in SI units.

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
#: calibration.zarr's format: 2 adds `pose_index`, the session's legs at several gripper orientations (a per-pad
#: calibration matrix needs loads along x, y and z); a version-1 session (one leg, weights hanging along −z) still
#: imports, and calibrates to the scalar of old
CALIBRATION_FORMAT_VERSION = 2
CALIBRATION_FORMAT_VERSIONS = (1, 2)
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
    return ArraySpec(dims=dims, dtype=dtype, units=units, description=description, finite=True, **kw)


MEASURED = ArtifactSpec(
    name="measured",
    version=FORMAT_VERSION,
    description="Episodes recorded on the rig: poses, markers, table height; tools as point clouds",
    sizes={"pose": 7, "sensor": 2, "marker": 63, "channel": 3, "xyz": 3, "corner": 3},
    arrays={
        "t": _f(("frame",), "float64", "s", "since the start of the session; strictly increasing", bounds=(0.0, 1e5)),
        "episode": _f(("frame",), "int32", "index"),
        "tool": _f(("frame",), "int32", "index", "index into the per-tool arrays"),
        "hand_pose": _f(
            ("frame", "pose"),
            "float64",
            "m | quaternion xyzw",
            bounds=(-10.0, 10.0),
            description="gripper frame G in the world",
        ),
        "tool_pose": _f(
            ("frame", "pose"),
            "float64",
            "m | quaternion xyzw",
            bounds=(-10.0, 10.0),
            description="tool frame in the world",
        ),
        "command_pose": _f(
            ("frame", "pose"),
            "float64",
            "m | quaternion xyzw",
            bounds=(-10.0, 10.0),
            description="commanded hand pose (trajectory)",
        ),
        "markers": _f(
            ("frame", "sensor", "marker", "channel"), "float32", "m", "u_x, u_y, e per marker", bounds=(-0.05, 0.05)
        ),
        "table_z": _f(("frame",), "float64", "m", "measured table-top height", bounds=(-1.0, 2.0)),
        "frame_offsets": _f((offsets_dim("episode"),), "int64", "index", "frames of each episode"),
        "episode_tool": _f(("episode",), "int32", "index"),
        "grasp_half_gap": _f(("episode",), "float64", "m", "half the gripper opening", bounds=(0.0, 0.05)),
        "tool_category": _f(("tool",), "int8", "index", "index into attrs category_names"),
        "tool_points": _f(
            ("tool", "point", "xyz"), "float32", "m", "observed surface points, tool frame", bounds=(-1.0, 1.0)
        ),
        "tool_normals": _f(("tool", "point", "xyz"), "float32", "1", "outward unit normals", bounds=(-1.0, 1.0)),
        "vertices": _f(("vertex", "xyz"), "float64", "m", "optional tool mesh, tool frame", bounds=(-1.0, 1.0)),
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
        "t": _f(("frame",), "float64", "s", bounds=(0.0, 1e5)),
        "markers": _f(("frame", "sensor", "marker", "channel"), "float32", "m", bounds=(-0.05, 0.05)),
        "applied_wrench": _f(
            ("frame", "dof"),
            "float64",
            "N | N m",
            "known wrench of the weights on the gripper, in G (the grasp-wrench convention)",
            bounds=(-1e4, 1e4),
        ),
        "load_mass": _f(("frame",), "float64", "kg", "mass on the block", bounds=(0.0, 100.0)),
        "loading": _f(("frame",), "int8", "index", "1 while loading, -1 while unloading, 0 at rest", bounds=(-1, 1)),
        "pose_index": _f(
            ("frame",),
            "int8",
            "index",
            "the session's leg (one gripper orientation, its own unloaded reference); format 2",
            bounds=(0, 63),
        ),
    },
    optional=("pose_index",),
    attrs=("format_version", "sensor_layout", "sensor_model", "block"),
)


#: per-marker stiffness of the rig's nominal linear model (N/m). The GelSight Mini's is ~11.5 N/m
#: tangential and ~46 N/m normal (TacSL's 1400-1500 N/m overall over 126 markers); four decades either
#: side covers any gel, while 1e300 overflows the tactile wrench to inf.
STIFFNESS_BOUNDS = (1e-3, 1e5)
#: the reference block: mass (kg) and half its grasped width (m)
BLOCK_BOUNDS = {"mass": (1e-4, 100.0), "grasp_half_gap": (1e-4, 0.05)}
#: the layout fields the pipeline relies on (other keys of sensor_layout are free text)
LAYOUT_FIELDS = ("pads", "rows", "cols", "pitch_m", "channels")
#: the weights pull a level gripper down: F_z per kg of load_mass, within 20 % of −g
GRAVITY = 9.81
LOAD_SLOPE_TOLERANCE = 0.2
#: the mesh arrays come together or not at all
MESH_ARRAYS = ("vertices", "vertex_offsets", "faces", "face_offsets")


def _quat_norm_check(name: str, poses: np.ndarray) -> None:
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_TOLERANCE)
    if bad.size:
        raise MeasurementError(
            f"measured.{name}: expected unit quaternions (|q| within {QUAT_TOLERANCE} of 1), "
            f"found |q| = {norms[bad[0]]:.6g} at frame {int(bad[0])} ({bad.size} frames)"
        )


def check_present(group: str, present: set[str]) -> None:
    """Optional arrays that only make sense together (the mesh: data and its offsets) are all there or none."""
    if group != "measured":
        return
    have = [n for n in MESH_ARRAYS if n in present]
    if have and len(have) != len(MESH_ARRAYS):
        missing = [n for n in MESH_ARRAYS if n not in present]
        raise MeasurementError(
            f"measured.{missing[0]}: expected all of the mesh arrays {', '.join(MESH_ARRAYS)} "
            f"or none, found only {', '.join(have)}"
        )


def check_measured(
    get: Callable[[str], np.ndarray], attrs: dict | None = None, present: set[str] | None = None
) -> None:
    """Semantic rules of measured.zarr over arrays already checked for dims, dtype, sizes and finiteness."""
    t = get("t")
    n_tools = len(get("tool_category"))
    if len(t) == 0:
        raise MeasurementError("measured.t: expected at least 1 frame, found 0 (an empty recording)")
    if n_tools == 0:
        raise MeasurementError("measured.tool_category: expected at least 1 tool, found 0")
    if get("tool_points").shape[1] == 0:
        raise MeasurementError("measured.tool_points: expected at least 1 point per tool, found 0")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise MeasurementError(
            f"measured.t: expected strictly increasing times, found t[{i + 1}] = {t[i + 1]} after t[{i}] = {t[i]}"
        )
    for name in ("hand_pose", "tool_pose", "command_pose"):
        _quat_norm_check(name, get(name))
    off, episode = get("frame_offsets"), get("episode")
    expected = np.repeat(np.arange(len(off) - 1), np.diff(off))
    if not np.array_equal(episode, expected):
        i = int(np.flatnonzero(episode != expected)[0])
        raise MeasurementError(
            f"measured.episode: expected episode {expected[i]} at frame {i} (from frame_offsets), found {episode[i]}"
        )
    for name, idx in (("tool", get("tool")), ("episode_tool", get("episode_tool"))):
        if idx.size and (idx.min() < 0 or idx.max() >= n_tools):
            raise MeasurementError(
                f"measured.{name}: expected tool indices in [0, {n_tools - 1}], found [{idx.min()}, {idx.max()}]"
            )
    if not np.array_equal(get("tool"), np.repeat(get("episode_tool"), np.diff(off))):
        raise MeasurementError("measured.tool: expected each frame's tool to be its episode's episode_tool")
    norms = np.linalg.norm(get("tool_normals"), axis=-1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise MeasurementError(
            f"measured.tool_normals: expected unit vectors, found norms in [{norms.min():.4g}, {norms.max():.4g}]"
        )
    names = (attrs or {}).get("category_names")
    if attrs is not None:
        cat = get("tool_category")
        n_cat = len(names) if isinstance(names, list) else 0
        if cat.size and (cat.min() < 0 or cat.max() >= n_cat):
            raise MeasurementError(
                f"measured.tool_category: expected indices into attrs category_names [0, {n_cat - 1}], "
                f"found [{cat.min()}, {cat.max()}]"
            )
    if present is not None and "faces" in present:
        faces, f_off, v_off = get("faces"), get("face_offsets"), get("vertex_offsets")
        if faces.size:
            per_face = np.repeat(np.diff(v_off), np.diff(f_off))  # each face's tool vertex count
            bad = np.flatnonzero((faces.min(axis=1) < 0) | (faces.max(axis=1) >= per_face))
            if bad.size:
                i = int(bad[0])
                raise MeasurementError(
                    f"measured.faces: expected vertex indices in [0, {per_face[i] - 1}] (local to the "
                    f"tool's vertex block), found {faces[i].tolist()} at face {i} ({bad.size} faces)"
                )


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_attrs(group: str, attrs: dict, required: dict[str, tuple[str, ...]]) -> None:
    """Attributes the pipeline reads (e.g. sensor_model.k_t) must be there, with plausible numbers."""
    version = attrs.get("format_version")
    versions = CALIBRATION_FORMAT_VERSIONS if group == "calibration" else (FORMAT_VERSION,)
    if not _number(version) or version not in versions:
        want = " or ".join(str(v) for v in versions)
        raise MeasurementError(f"{group}.attrs.format_version: expected {want}, found {version!r}")
    layout = attrs.get("sensor_layout")
    if not isinstance(layout, dict):
        raise MeasurementError(
            f"{group}.attrs.sensor_layout: expected a mapping ({', '.join(LAYOUT_FIELDS)}), found {layout!r}"
        )
    for key in LAYOUT_FIELDS:
        want, got = SENSOR_LAYOUT[key], layout.get(key)
        same = (
            (_number(got) and abs(float(got) - float(want)) <= 1e-9 * abs(float(want)))
            if _number(want)
            else got == want
        )
        if not same:
            raise MeasurementError(
                f"{group}.attrs.sensor_layout.{key}: expected {want!r} (2 pads x 7 x 9 markers, "
                f"2 mm pitch), found {got!r}"
            )
    for key, fields in required.items():
        value = attrs.get(key)
        if not isinstance(value, dict):
            raise MeasurementError(f"{group}.attrs.{key}: expected a mapping with {', '.join(fields)}, found {value!r}")
        for f in fields:
            v = value.get(f)
            if not _number(v) or not v > 0:
                raise MeasurementError(f"{group}.attrs.{key}.{f}: expected a positive number, found {v!r}")
            lo, hi = STIFFNESS_BOUNDS if key == "sensor_model" else BLOCK_BOUNDS.get(f, (0.0, float("inf")))
            if not lo <= v <= hi:
                unit = "N/m per marker" if key == "sensor_model" else ("kg" if f == "mass" else "m")
                raise MeasurementError(f"{group}.attrs.{key}.{f}: expected {lo:g} ≤ value ≤ {hi:g} {unit}, found {v!r}")
    if group == "measured":
        names = attrs.get("category_names")
        if (
            not isinstance(names, list)
            or not names
            or not all(isinstance(n, str) and n for n in names)
            or len(set(names)) != len(names)
        ):
            raise MeasurementError(f"measured.attrs.category_names: expected a list of distinct names, found {names!r}")


def check_same_sensor(measured: dict, calibration: dict) -> None:
    """The calibration must be of the sensor that recorded the episodes (same nominal model)."""
    for f in MEASURED_ATTRS["sensor_model"]:
        a, b = measured["sensor_model"][f], calibration["sensor_model"][f]
        if abs(a - b) > 1e-9 * max(abs(a), abs(b)):
            raise MeasurementError(
                f"calibration.attrs.sensor_model.{f}: expected the measured recording's {a!r} (one sensor), found {b!r}"
            )


MEASURED_ATTRS = {"sensor_model": ("k_t", "k_n")}
CALIBRATION_ATTRS = {"sensor_model": ("k_t", "k_n"), "block": ("mass", "grasp_half_gap")}


def check_calibration(get: Callable[[str], np.ndarray], version: int = CALIBRATION_FORMAT_VERSION) -> None:
    t = get("t")
    if len(t) < 2:
        raise MeasurementError(f"calibration.t: expected at least 2 frames (unloaded and loaded), found {len(t)}")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise MeasurementError(
            f"calibration.t: expected strictly increasing times, found t[{i + 1}] = {t[i + 1]} after t[{i}] = {t[i]}"
        )
    load = get("load_mass")
    legs = calibration_legs(get, version)
    for leg in np.unique(legs):
        on = legs == leg
        where = f" in leg {leg} (pose_index)" if version >= 2 else ""
        if np.ptp(load[on]) <= 0:
            raise MeasurementError(
                f"calibration.load_mass: expected at least two distinct loads{where}, found one ({load[on][0]} kg)"
            )
        if not np.any(load[on] == 0):
            raise MeasurementError(
                f"calibration.load_mass: expected unloaded frames (0 kg, the reference){where}, found loads from "
                f"{load[on].min()} kg"
            )
        _check_load_slope(get("applied_wrench")[on, :3], load[on], version, where)


def calibration_legs(get: Callable[[str], np.ndarray], version: int) -> np.ndarray:
    """The leg of every frame: `pose_index` in format 2 (required there), one leg in format 1."""
    if version < 2:
        return np.zeros(len(get("t")), dtype=np.int8)
    try:
        legs = get("pose_index")
    except KeyError:
        raise MeasurementError(
            "calibration.pose_index: expected in format 2 (the leg of each frame), found missing"
        ) from None
    if len(legs) != len(get("t")):
        raise MeasurementError(f"calibration.pose_index: expected {len(get('t'))} frames, found {len(legs)}")
    return legs


def _check_load_slope(force: np.ndarray, load: np.ndarray, version: int, where: str) -> None:
    """The weights' force grows as g per kg along one direction (−z in format 1: a level gripper): a flipped sign
    or a wrong axis would calibrate to a negative or meaningless gain and flip every label downstream."""
    dm = load - load.mean()
    slope = (dm @ (force - force.mean(axis=0))) / (dm @ dm)  # N/kg along x, y, z
    if version < 2:
        if abs(slope[2] + GRAVITY) > LOAD_SLOPE_TOLERANCE * GRAVITY:
            raise MeasurementError(
                f"calibration.applied_wrench: expected F_z ≈ −g·load_mass (slope −{GRAVITY} N/kg within "
                f"{LOAD_SLOPE_TOLERANCE:.0%}: the weights pull the level gripper down), found slope {slope[2]:.4g} N/kg"
            )
        return
    size = float(np.linalg.norm(slope))
    if abs(size - GRAVITY) > LOAD_SLOPE_TOLERANCE * GRAVITY:
        raise MeasurementError(
            f"calibration.applied_wrench: expected |F| ≈ g·load_mass{where} ({GRAVITY} N/kg within "
            f"{LOAD_SLOPE_TOLERANCE:.0%}), found {size:.4g} N/kg"
        )
