"""The malformed-recording corpus: cases generated from docs/measurement-format.md's rules.

Every case starts from one valid recording (tests/reliability/recording.py) and breaks one rule: an array
(missing, dtype, dims, dimension_names, NaN/inf, bounds, fixed sizes), an attribute, a semantic rule, or
the bytes on disk (with and without the manifest). Each must end in exit code 2 with one `error:` line that
names the right array or field, no traceback, and artifacts/ exactly as it was (a previous import intact).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import zarr
from typer.testing import CliRunner

from commands.cli import app
from physics.world import Recording
from pipeline.store import LOCK_DIR
from schemas.measurement import CALIBRATION, MEASURED
from stages.recording import export_recording
from tests.conftest import write_params
from tests.reliability.recording import Rec, make_recording, write_recording

runner = CliRunner()


@dataclass(frozen=True)
class Case:
    """One malformation: `rec` edits the arrays/attrs before writing; `disk` edits the written directory
    (exported with its manifest; `manifest=False` removes it first). `expect`: text the error must hold."""

    name: str
    expect: str
    rec: Callable[[Rec], None] | None = None
    disk: Callable[[Path], None] | None = None
    manifest: bool = True
    slow: bool = False


def _group(rec: Rec, where: str) -> dict[str, np.ndarray]:
    return rec.measured if where == "measured" else rec.calibration


def _spec(where: str):
    return MEASURED if where == "measured" else CALIBRATION


def _poke(where: str, name: str, value: float, index: int = 1) -> Callable[[Rec], None]:
    def f(rec: Rec) -> None:
        a = _group(rec, where)[name].copy()
        a.reshape(-1)[index % a.size] = value
        _group(rec, where)[name] = a

    return f


def _set(where: str, name: str, fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[Rec], None]:
    def f(rec: Rec) -> None:
        _group(rec, where)[name] = fn(_group(rec, where)[name])

    return f


def _del(where: str, name: str) -> Callable[[Rec], None]:
    return lambda rec: _group(rec, where).pop(name)


def _attr(where: str, path: str, value: object) -> Callable[[Rec], None]:
    """Set (or with value ... delete) attrs key `a.b` of a group."""

    def f(rec: Rec) -> None:
        attrs = rec.measured_attrs if where == "measured" else rec.calibration_attrs
        *parents, last = path.split(".")
        for p in parents:
            attrs = attrs[p]
        if value is ...:
            attrs.pop(last)
        else:
            attrs[last] = value

    return f


def _dims(where: str, name: str, dims: tuple[str, ...] | None) -> Callable[[Rec], None]:
    return lambda rec: rec.dims.__setitem__(f"{where}.{name}", dims)


def _format_2(rec: Rec) -> None:
    """The base session as a format-2 one leg long (`pose_index` all 0): what the cases of format 2's array break."""
    rec.calibration["pose_index"] = np.zeros(len(rec.calibration["t"]), dtype=np.int8)
    rec.calibration_attrs["format_version"] = 2


def _both(*fns: Callable[[Rec], None]) -> Callable[[Rec], None]:
    def f(rec: Rec) -> None:
        for fn in fns:
            fn(rec)

    return f


# ---------------------------------------------------------------------------------------- generated cases
def _array_cases() -> list[Case]:
    """Every array of both groups: missing, wrong dtype, wrong ndim, no/wrong dimension_names, non-finite,
    out of its bounds, a wrong fixed size."""
    cases = []
    for where in ("measured", "calibration"):
        spec = _spec(where)
        for name, a in spec.arrays.items():
            tag = f"{where}.{name}"
            n_before = len(cases)
            if name not in spec.optional:
                cases.append(Case(f"{tag} missing", f"array {name!r} missing", rec=_del(where, name)))
            other = "int64" if np.dtype(a.dtype).kind == "f" else "float64"
            cases.append(
                Case(
                    f"{tag} dtype {other}",
                    f"{name}: expected dtype {a.dtype}, found {other}",
                    rec=_set(where, name, lambda v, o=other: v.astype(o)),
                )
            )
            cases.append(
                Case(
                    f"{tag} extra dim",
                    f"{name}: expected {len(a.dims)} dims",
                    rec=_set(where, name, lambda v: v[..., None]),
                )
            )
            cases.append(
                Case(f"{tag} no dimension_names", f"{name}: expected dimension_names", rec=_dims(where, name, None))
            )
            cases.append(
                Case(
                    f"{tag} renamed dims",
                    f"{name}: expected dimension_names",
                    rec=_dims(where, name, tuple(f"x{i}" for i in range(len(a.dims)))),
                )
            )
            if np.dtype(a.dtype).kind == "f":
                for value in (np.nan, np.inf):
                    cases.append(
                        Case(f"{tag} {value}", f"{name}: expected finite values", rec=_poke(where, name, value))
                    )
            if a.bounds is not None:
                cases.append(
                    Case(
                        f"{tag} above bounds",
                        f"{name}: expected values within",
                        rec=_poke(where, name, a.bounds[1] * 2 + 1),
                    )
                )
            for axis, dim in enumerate(a.dims):
                if axis and dim in spec.sizes:
                    cases.append(
                        Case(
                            f"{tag} {dim} size",
                            f"dim {dim!r} expected size {spec.sizes[dim]}",
                            rec=_set(where, name, lambda v, ax=axis: np.delete(v, 0, axis=ax)),
                        )
                    )
            if (where, name) == ("calibration", "pose_index"):  # the base session is format 1: make it 2 first
                cases[n_before:] = [
                    dataclasses.replace(c, rec=_both(_format_2, c.rec)) if c.rec else c for c in cases[n_before:]
                ]
    return cases


def _flip_wrench(rec: Rec) -> None:
    rec.calibration["applied_wrench"] = -rec.calibration["applied_wrench"]


def _wrench_on_x(rec: Rec) -> None:
    w = rec.calibration["applied_wrench"]
    rec.calibration["applied_wrench"] = w[:, [2, 1, 0, 3, 4, 5]].copy()


def _drop_frames(where: str, n: int) -> Callable[[Rec], None]:
    def f(rec: Rec) -> None:
        g = _group(rec, where)
        for k in ("t", "markers", "applied_wrench", "load_mass", "loading"):
            if k in g:
                g[k] = g[k][:n]

    return f


def _no_frames(rec: Rec) -> None:
    m = rec.measured
    for k in ("t", "episode", "tool", "hand_pose", "tool_pose", "command_pose", "markers", "table_z"):
        m[k] = m[k][:0]
    m["frame_offsets"] = np.zeros_like(m["frame_offsets"])


def _no_tools(rec: Rec) -> None:
    _no_frames(rec)
    m = rec.measured
    m["frame_offsets"], m["episode_tool"], m["grasp_half_gap"] = (
        m["frame_offsets"][:1],
        m["episode_tool"][:0],
        m["grasp_half_gap"][:0],
    )
    for k in ("tool_category", "tool_points", "tool_normals"):
        m[k] = m[k][:0]
    for k in ("vertices", "vertex_offsets", "faces", "face_offsets"):
        m.pop(k)


SEMANTIC = [
    Case(
        "t not increasing",
        "measured.t: expected strictly increasing",
        rec=_set("measured", "t", lambda t: t[::-1].copy()),
    ),
    Case("t repeated", "measured.t: expected strictly increasing", rec=_poke("measured", "t", 0.0, 1)),
    Case(
        "hand quaternion not unit",
        "measured.hand_pose: expected unit quaternions",
        rec=_poke("measured", "hand_pose", 2.0, 6),
    ),
    Case(
        "tool quaternion zero",
        "measured.tool_pose: expected unit quaternions",
        rec=_set("measured", "tool_pose", lambda a: np.concatenate([a[:, :3], 0 * a[:, 3:]], axis=1)),
    ),
    Case(
        "command quaternion not unit",
        "measured.command_pose: expected unit quaternions",
        rec=_poke("measured", "command_pose", 0.5, 13),
    ),
    Case("episode mislabelled", "measured.episode: expected episode", rec=_poke("measured", "episode", 1, 0)),
    Case("frame_offsets not reaching the end", "(= frame_offsets[-1])", rec=_poke("measured", "frame_offsets", 30, 2)),
    Case(
        "frame_offsets decreasing",
        "measured.frame_offsets: expected non-decreasing",
        rec=_set("measured", "frame_offsets", lambda a: np.array([0, 30, 10, 40][: len(a)], dtype=np.int64)),
    ),
    Case("frame_offsets not from 0", "frame_offsets", rec=_poke("measured", "frame_offsets", 5, 0)),
    Case("tool index out of range", "measured.tool: expected tool indices", rec=_poke("measured", "tool", 5, 0)),
    Case("tool negative", "measured.tool: expected tool indices", rec=_poke("measured", "tool", -1, 0)),
    Case(
        "episode_tool out of range",
        "measured.episode_tool: expected tool indices",
        rec=_poke("measured", "episode_tool", 2, 0),
    ),
    Case(
        "tool differs from episode_tool",
        "measured.tool: expected each frame's tool",
        rec=_set("measured", "tool", lambda a: 1 - a),
    ),
    Case(
        "tool_category out of range",
        "measured.tool_category: expected indices into attrs category_names",
        rec=_poke("measured", "tool_category", 3, 0),
    ),
    Case(
        "tool_category negative",
        "measured.tool_category: expected indices",
        rec=_poke("measured", "tool_category", -1, 0),
    ),
    Case(
        "normals not unit",
        "measured.tool_normals: expected unit vectors",
        rec=_set("measured", "tool_normals", lambda a: a * 0.5),
    ),
    Case(
        "face index out of range",
        "measured.faces: expected vertex indices in [0, 3]",
        rec=_poke("measured", "faces", 4, 5),
    ),
    Case("face index negative", "measured.faces: expected vertex indices", rec=_poke("measured", "faces", -1, 2)),
    Case(
        "faces deleted, offsets kept", "measured.faces: expected all of the mesh arrays", rec=_del("measured", "faces")
    ),
    Case(
        "vertices deleted, offsets kept",
        "measured.vertices: expected all of the mesh arrays",
        rec=_del("measured", "vertices"),
    ),
    Case(
        "vertex_offsets beyond the vertices",
        "measured.vertices: expected leading size",
        rec=_poke("measured", "vertex_offsets", 9, 2),
    ),
    Case("face_offsets one short", "(from face_offsets)", rec=_set("measured", "face_offsets", lambda a: a[:-1])),
    Case("zero frames", "measured.t: expected at least 1 frame", rec=_no_frames),
    Case("zero frames and zero tools", "measured.t: expected at least 1 frame", rec=_no_tools),
    Case(
        "zero tool points",
        "measured.tool_points: expected at least 1 point",
        rec=_both(
            _set("measured", "tool_points", lambda a: a[:, :0]), _set("measured", "tool_normals", lambda a: a[:, :0])
        ),
    ),
    Case(
        "frames disagree across arrays", "dim 'frame' expected size", rec=_set("measured", "markers", lambda a: a[:-1])
    ),
    Case("calibration empty", "calibration.t: expected at least 2 frames", rec=_drop_frames("calibration", 0)),
    Case("calibration one frame", "calibration.t: expected at least 2 frames", rec=_drop_frames("calibration", 1)),
    Case(
        "calibration t not increasing",
        "calibration.t: expected strictly increasing",
        rec=_set("calibration", "t", lambda t: t[::-1].copy()),
    ),
    Case(
        "calibration one load",
        "calibration.load_mass: expected at least two distinct loads",
        rec=_set("calibration", "load_mass", lambda a: np.zeros_like(a)),
    ),
    Case(
        "calibration no unloaded frame",
        "calibration.load_mass: expected unloaded frames",
        rec=_set("calibration", "load_mass", lambda a: a + 0.05),
    ),
    Case(
        "calibration format 2 without its legs",
        "calibration.pose_index: expected in format 2 (the leg of each frame), found missing",
        rec=_attr("calibration", "format_version", 2),
    ),
    Case(
        "calibration format 2, a leg without its reference",
        "calibration.load_mass: expected unloaded frames (0 kg, the reference) in leg 1 (pose_index)",
        rec=_both(
            _format_2,
            _set("calibration", "pose_index", lambda a: (np.arange(len(a)) >= 10).astype(np.int8)),
            _set("calibration", "load_mass", lambda a: np.where(np.arange(len(a)) >= 10, a + 0.05, a)),
        ),
    ),
    Case(
        "calibration format 3",
        "calibration.attrs.format_version: expected 1 or 2, found 3",
        rec=_attr("calibration", "format_version", 3),
    ),
    Case(
        "calibration wrench sign flipped", "calibration.applied_wrench: expected F_z ≈ −g·load_mass", rec=_flip_wrench
    ),
    Case(
        "calibration wrench on the x axis", "calibration.applied_wrench: expected F_z ≈ −g·load_mass", rec=_wrench_on_x
    ),
    Case(
        "calibration wrench in grams",
        "calibration.applied_wrench: expected F_z",
        rec=_set("calibration", "applied_wrench", lambda a: a * 1000 / 9.81),
    ),
    Case(
        "calibration loading out of range",
        "calibration.loading: expected values within",
        rec=_poke("calibration", "loading", 2, 0),
    ),
    Case(
        "calibration markers 3 pads",
        "dim 'sensor' expected size 2",
        rec=_set("calibration", "markers", lambda a: np.concatenate([a, a[:, :1]], axis=1)),
    ),
]

ATTRS = [
    Case(
        "format_version missing",
        "measured.attrs.format_version: expected 1, found None",
        rec=_attr("measured", "format_version", ...),
    ),
    Case(
        "format_version 2",
        "measured.attrs.format_version: expected 1, found 2",
        rec=_attr("measured", "format_version", 2),
    ),
    Case(
        "format_version string",
        "measured.attrs.format_version: expected 1, found '1'",
        rec=_attr("measured", "format_version", "1"),
    ),
    Case(
        "format_version true",
        "measured.attrs.format_version: expected 1, found True",
        rec=_attr("measured", "format_version", True),
    ),
    Case(
        "calibration format_version 0",
        "calibration.attrs.format_version: expected 1",
        rec=_attr("calibration", "format_version", 0),
    ),
    Case(
        "layout missing",
        "measured.attrs.sensor_layout: expected a mapping",
        rec=_attr("measured", "sensor_layout", ...),
    ),
    Case(
        "layout 3 pads", "measured.attrs.sensor_layout.pads: expected 2", rec=_attr("measured", "sensor_layout.pads", 3)
    ),
    Case(
        "layout 8 rows", "measured.attrs.sensor_layout.rows: expected 7", rec=_attr("measured", "sensor_layout.rows", 8)
    ),
    Case(
        "layout 3 mm pitch",
        "measured.attrs.sensor_layout.pitch_m: expected 0.002",
        rec=_attr("measured", "sensor_layout.pitch_m", 0.003),
    ),
    Case(
        "layout channels swapped",
        "measured.attrs.sensor_layout.channels",
        rec=_attr("measured", "sensor_layout.channels", ["u_y", "u_x", "e"]),
    ),
    Case(
        "calibration layout 9 cols",
        "calibration.attrs.sensor_layout.cols: expected 9",
        rec=_attr("calibration", "sensor_layout.cols", 10),
    ),
    Case(
        "sensor_model missing",
        "measured.attrs.sensor_model: expected a mapping",
        rec=_attr("measured", "sensor_model", ...),
    ),
    Case(
        "k_t missing",
        "measured.attrs.sensor_model.k_t: expected a positive number",
        rec=_attr("measured", "sensor_model.k_t", ...),
    ),
    Case(
        "k_t zero",
        "measured.attrs.sensor_model.k_t: expected a positive number",
        rec=_attr("measured", "sensor_model.k_t", 0),
    ),
    Case(
        "k_t negative",
        "measured.attrs.sensor_model.k_t: expected a positive number",
        rec=_attr("measured", "sensor_model.k_t", -11.5),
    ),
    Case(
        "k_t 1e300",
        "measured.attrs.sensor_model.k_t: expected 0.001 ≤ value ≤ 100000",
        rec=_attr("measured", "sensor_model.k_t", 1e300),
    ),
    Case(
        "k_n 1e-9",
        "measured.attrs.sensor_model.k_n: expected 0.001 ≤ value",
        rec=_attr("measured", "sensor_model.k_n", 1e-9),
    ),
    Case(
        "k_t string",
        "measured.attrs.sensor_model.k_t: expected a positive number",
        rec=_attr("measured", "sensor_model.k_t", "11.5"),
    ),
    Case(
        "k_t boolean",
        "measured.attrs.sensor_model.k_t: expected a positive number",
        rec=_attr("measured", "sensor_model.k_t", True),
    ),
    Case(
        "calibration k_t 1e300",
        "calibration.attrs.sensor_model.k_t: expected",
        rec=_attr("calibration", "sensor_model.k_t", 1e300),
    ),
    Case(
        "calibration of another sensor",
        "calibration.attrs.sensor_model.k_t: expected the measured recording's 11.5",
        rec=_attr("calibration", "sensor_model.k_t", 12.5),
    ),
    Case("block missing", "calibration.attrs.block: expected a mapping", rec=_attr("calibration", "block", ...)),
    Case(
        "block mass missing",
        "calibration.attrs.block.mass: expected a positive number",
        rec=_attr("calibration", "block.mass", ...),
    ),
    Case(
        "block mass 1 t",
        "calibration.attrs.block.mass: expected 0.0001 ≤ value ≤ 100 kg",
        rec=_attr("calibration", "block.mass", 1000.0),
    ),
    Case(
        "block gap 1 m",
        "calibration.attrs.block.grasp_half_gap: expected",
        rec=_attr("calibration", "block.grasp_half_gap", 1.0),
    ),
    Case(
        "category_names missing",
        "measured.attrs.category_names: expected a list",
        rec=_attr("measured", "category_names", ...),
    ),
    Case(
        "category_names empty",
        "measured.attrs.category_names: expected a list",
        rec=_attr("measured", "category_names", []),
    ),
    Case(
        "category_names repeated",
        "measured.attrs.category_names: expected a list of distinct",
        rec=_attr("measured", "category_names", ["scraper", "scraper", "peeler"]),
    ),
    Case("category_names numbers", "measured.attrs.category_names", rec=_attr("measured", "category_names", [1, 2, 3])),
]


# ---------------------------------------------------------------------------------------- on disk
def _first_chunk(rec: Path, array: str) -> Path:
    return sorted(p for p in (rec / "measured.zarr" / array).rglob("*") if p.is_file() and p.name != "zarr.json")[0]


def _flip_bit(array: str) -> Callable[[Path], None]:
    def f(rec: Path) -> None:
        chunk = _first_chunk(rec, array)
        data = bytearray(chunk.read_bytes())
        data[len(data) // 2] ^= 0x10
        chunk.write_bytes(bytes(data))

    return f


def _delete_chunk(array: str) -> Callable[[Path], None]:
    return lambda rec: _first_chunk(rec, array).unlink()


def _truncate(array: str, keep: float) -> Callable[[Path], None]:
    def f(rec: Path) -> None:
        chunk = _first_chunk(rec, array)
        data = chunk.read_bytes()
        chunk.write_bytes(data[: int(len(data) * keep)])

    return f


def _corrupt_index(array: str) -> Callable[[Path], None]:
    def f(rec: Path) -> None:  # the shard index sits at the end (index_location: end)
        chunk = _first_chunk(rec, array)
        data = bytearray(chunk.read_bytes())
        data[-20:-4] = b"\xff" * 16
        chunk.write_bytes(bytes(data))

    return f


def _edit_json(rel: str, fn: Callable[[dict], None]) -> Callable[[Path], None]:
    def f(rec: Path) -> None:
        path = rec / rel
        doc = json.loads(path.read_text())
        fn(doc)
        path.write_text(json.dumps(doc))

    return f


def _write(rel: str, data: bytes) -> Callable[[Path], None]:
    return lambda rec: (rec / rel).write_bytes(data)


def _shape(frames: int) -> Callable[[dict], None]:
    return lambda doc: doc.__setitem__("shape", [frames, *doc["shape"][1:]])


FRAME_ARRAYS = ("t", "episode", "tool", "hand_pose", "tool_pose", "command_pose", "markers", "table_z")


def _declare_frames(rec: Path, frames: int) -> None:
    """A forged recording: every per-frame array's zarr.json declares `frames` (their chunks stay as they
    are), and the offsets, rewritten, agree: only the declared size gives it away."""
    for name in FRAME_ARRAYS:
        _edit_json(f"measured.zarr/{name}/zarr.json", _shape(frames))(rec)
    g = zarr.open_group(str(rec / "measured.zarr"), mode="a")
    del g["frame_offsets"]
    a = g.create_array("frame_offsets", shape=(3,), dtype="int64", dimension_names=("episode_offset",))
    a[...] = np.array([0, frames // 2, frames])


def _codec(doc: dict) -> None:
    doc["codecs"][0]["configuration"]["codecs"][1]["name"] = "no-such-codec"


def _symlink(rec: Path) -> None:
    outside = rec.parent / "outside.bin"
    outside.write_bytes(b"x")
    os.symlink(outside, rec / "measured.zarr" / "sneaky")


def _extra_array(rec: Path) -> None:
    zarr.open_group(str(rec / "measured.zarr"), mode="a").create_array(
        "surprise", shape=(3,), dtype="f8", dimension_names=("x",)
    )


def _extra_group(rec: Path) -> None:
    zarr.open_group(str(rec / "measured.zarr"), mode="a").create_group("nested")


DISK = [
    # with the manifest: any change to the bytes is caught before a chunk is decoded
    Case("bit flipped in a markers shard", "expected sha256", disk=_flip_bit("markers")),
    Case("bit flipped in t", "expected sha256", disk=_flip_bit("t")),
    Case("chunk file deleted", "expected by manifest.json, found missing", disk=_delete_chunk("markers")),
    Case(
        "file added",
        "expected only the files listed in manifest.json",
        disk=_write("measured.zarr/markers/c/9", b"\0" * 64),
    ),
    Case("manifest not JSON", "manifest.json: expected JSON", disk=_write("manifest.json", b"{not json")),
    Case(
        "manifest of another format", "manifest.json: expected format", disk=_write("manifest.json", b'{"files": {}}')
    ),
    Case("manifest binary", "manifest.json: expected JSON", disk=_write("manifest.json", bytes(range(256)))),
    Case(
        "zarr.json edited under the manifest",
        "expected sha256",
        disk=_edit_json("measured.zarr/zarr.json", lambda d: d["attributes"].update(rig="x")),
    ),
    # without it: what zarr and the rules can still see
    Case(
        "no manifest, truncated shard",
        "measured.markers: expected readable chunks",
        disk=_truncate("markers", 0.5),
        manifest=False,
    ),
    Case(
        "no manifest, corrupt shard index",
        "measured.markers: expected readable chunks",
        disk=_corrupt_index("markers"),
        manifest=False,
    ),
    Case(
        "no manifest, group zarr.json invalid",
        "measured.zarr/zarr.json: expected zarr v3 group metadata",
        disk=_write("measured.zarr/zarr.json", b'{"zarr_format": 3, "node_type"'),
        manifest=False,
    ),
    Case(
        "no manifest, group zarr.json binary",
        "measured.zarr/zarr.json: expected zarr v3 group metadata",
        disk=_write("measured.zarr/zarr.json", bytes(range(256)) * 4),
        manifest=False,
    ),
    Case(
        "no manifest, array zarr.json invalid",
        "measured.markers: expected readable zarr v3 array metadata",
        disk=_write("measured.zarr/markers/zarr.json", b"[]"),
        manifest=False,
    ),
    Case(
        "no manifest, unknown codec",
        "measured.markers: expected readable zarr v3 array metadata",
        disk=_edit_json("measured.zarr/markers/zarr.json", _codec),
        manifest=False,
    ),
    Case(
        "no manifest, t declares 10^12 frames",
        "measured.t: dim 'frame' expected size",
        disk=_edit_json("measured.zarr/t/zarr.json", _shape(10**12)),
        manifest=False,
    ),
    Case(
        "no manifest, markers declare 10^12 frames",
        "measured.markers: dim 'frame' expected size",
        disk=_edit_json("measured.zarr/markers/zarr.json", _shape(10**12)),
        manifest=False,
    ),
    Case(
        "no manifest, 10^12 frames declared consistently",
        "measured.command_pose: expected at most 64 GiB declared",
        disk=lambda rec: _declare_frames(rec, 10**12),
        manifest=False,
    ),
    Case(
        "no manifest, 3e6 frames declared over a few KB",
        "measured.markers: shape (3000000, 2, 63, 3) declares 4326 MiB but only",
        disk=lambda rec: _declare_frames(rec, 3_000_000),
        manifest=False,
    ),
    Case(
        "no manifest, empty chunk file",
        "expected a non-empty chunk file",
        disk=_truncate("markers", 0.0),
        manifest=False,
    ),
    Case(
        "no manifest, chunk file deleted",
        "measured.markers: expected all",
        disk=_delete_chunk("markers"),
        manifest=False,
    ),
    Case(
        "no manifest, a chunk of zeros left out",
        "measured.table_z: expected all 1 chunk files",
        disk=_delete_chunk("table_z"),
        manifest=False,
    ),
    Case("no manifest, symlink", "symlinks are refused", disk=_symlink, manifest=False),
    Case("no manifest, extra array", "unexpected arrays or groups ['surprise']", disk=_extra_array, manifest=False),
    Case("no manifest, extra group", "unexpected arrays or groups ['nested']", disk=_extra_group, manifest=False),
    Case(
        "no manifest, calibration group gone",
        "calibration.zarr: not a zarr v3 group",
        disk=lambda rec: shutil.rmtree(rec / "calibration.zarr"),
        manifest=False,
    ),
    Case(
        "no manifest, an array directory without metadata",
        "array 'markers' missing",
        disk=lambda rec: (rec / "measured.zarr/markers/zarr.json").unlink(),
        manifest=False,
    ),
]

#: the default run: every on-disk case (they were the tracebacks), the array rules on two arrays, and the
#: malformations once imported silently; the rest of the corpus is in the slow set (each case
#: costs ~0.3-1 s of zarr I/O, and they differ only in the array or field they name)
DEFAULT_ARRAYS = ("measured.markers", "calibration.applied_wrench")
DEFAULT_CASES = {
    "calibration wrench sign flipped",
    "k_t 1e300",
    "tool_category out of range",
    "face index out of range",
    "face index negative",
    "layout 3 pads",
    "format_version 2",
    "calibration of another sensor",
    "faces deleted, offsets kept",
    "zero frames",
    "zero frames and zero tools",
    "calibration empty",
    "measured.t no dimension_names",
    "t not increasing",
    "hand quaternion not unit",
    "block mass 1 t",
}


def _tiered(cases: list[Case]) -> list[Case]:
    from dataclasses import replace

    return [
        c
        if c.disk is not None or c.name in DEFAULT_CASES or c.name.startswith(DEFAULT_ARRAYS)
        else replace(c, slow=True)
        for c in cases
    ]


CASES = {c.name: c for c in _tiered([*_array_cases(), *SEMANTIC, *ATTRS, *DISK])}


# ---------------------------------------------------------------------------------------- running
@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> tuple[Rec, Path]:
    """The valid recording, and a working root where it was imported once (the artifacts a bad import must keep)."""
    rec = make_recording()
    root = tmp_path_factory.mktemp("corpus-root")
    good = write_recording(rec.copy(), root / "good")
    exported = root / "exported"
    export_recording(Recording(rec.measured, rec.measured_attrs, rec.calibration, rec.calibration_attrs), exported)
    write_params(root / "params.yaml", {"measure": {"source": "import", "path": str(good)}})
    cwd = Path.cwd()
    os.chdir(root)
    try:
        res = runner.invoke(app, ["run", "stage", "measure"])
    finally:
        os.chdir(cwd)
    assert res.exit_code == 0, res.output
    return rec, root


def _snapshot(artifacts: Path) -> dict[str, bytes]:
    """Every file under artifacts/ with its bytes (lock files are not artifacts)."""
    return {
        str(p.relative_to(artifacts)): p.read_bytes()
        for p in sorted(artifacts.rglob("*"))
        if p.is_file() and LOCK_DIR not in p.parts
    }


def _import_params(path: Path, recording: Path) -> None:
    """Only the measure section (every other takes its default): `scf run stage` needs no more, and parsing
    the full defaults costs more than validating the recording."""
    path.write_text(json.dumps({"measure": {"source": "import", "path": str(recording)}}))


def refused(base: tuple[Rec, Path], case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    rec, root = base
    target = tmp_path / "rec"
    if case.disk is not None:
        shutil.copytree(root / "exported", target)
        if not case.manifest:
            (target / "manifest.json").unlink()
        case.disk(target)
    else:
        bad = rec.copy()
        assert case.rec is not None
        case.rec(bad)
        target.mkdir()
        write_recording(bad, target)
    work = tmp_path / "work"
    shutil.copytree(root / "artifacts", work / "artifacts", ignore=shutil.ignore_patterns(LOCK_DIR))
    _import_params(work / "params.yaml", target)
    before = _snapshot(work / "artifacts")
    monkeypatch.chdir(work)
    res = runner.invoke(app, ["run", "stage", "measure"])
    out = res.output
    assert res.exit_code == 2, f"{case.name}: exit {res.exit_code}\n{out[-3000:]}"
    assert "Traceback" not in out, out
    errors = [line for line in out.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, f"{case.name}: expected one error line, found {out!r}"
    assert case.expect in errors[0], f"{case.name}: {errors[0]!r} does not name {case.expect!r}"
    assert _snapshot(work / "artifacts") == before, "a refused import must leave artifacts/ untouched"
    return errors[0]


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if c.slow else n for n, c in CASES.items()])
def test_malformed_recording_is_refused(
    base: tuple[Rec, Path], name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    refused(base, CASES[name], tmp_path, monkeypatch)


def test_the_corpus_spans_the_format() -> None:
    assert len(CASES) >= 100
    named = " ".join(c.expect for c in CASES.values())
    for where, spec in (("measured", MEASURED), ("calibration", CALIBRATION)):
        for name in spec.arrays:
            assert f"{name}:" in named or f".{name}" in named, f"no case names {where}.{name}"
        for attr in spec.attrs:
            assert f"attrs.{attr}" in named or attr == "rig", f"no case names {where}.attrs.{attr}"


def test_the_base_recording_is_valid_with_and_without_manifest(
    base: tuple[Rec, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, root = base
    shutil.copytree(root / "exported", tmp_path / "rec")
    for manifest in (True, False):
        if not manifest:
            (tmp_path / "rec" / "manifest.json").unlink()
        write_params(tmp_path / "params.yaml", {"measure": {"source": "import", "path": str(tmp_path / "rec")}})
        monkeypatch.chdir(tmp_path)
        res = runner.invoke(app, ["run", "stage", "measure"])
        assert res.exit_code == 0, res.output
        assert ("warning:" in res.output and "no manifest.json" in res.output) is not manifest, res.output
