"""Stage `measure`: real measurements from a recording directory (`import`) or a synthetic world.

Both sources end in the same writer calls, so `scf world export` + `source: import` reproduces
`source: world` array for array.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from physics.effects import EffectError
from physics.environment import draw_environment
from physics.labels import EpisodeContacts, EpisodeGeometry, episode_forces, episode_probabilities
from physics.scene import EpisodeRecord, EpisodeSpec, SceneConfig, draw_episode
from physics.sensor import SensorState
from physics.tools import CATEGORIES, ToolGeometry, ToolRequest, generate_tool
from physics.world import (
    Protocol,
    calibration_pad,
    calibration_recording,
    measured_markers,
    nominal_sensor_model,
    observe_points,
    observe_table,
    world_effects,
)
from pipeline.context import StageContext
from pipeline.errors import ParamsError, SchemaError, UserError, warn
from pipeline.params import read_yaml, validate_document
from pipeline.runtime import item_rng, map_items
from pipeline.store import ArtifactWriter, check_declared_sizes, check_values, open_artifact
from schemas.measurement import (
    CALIBRATION,
    FORMAT_VERSION,
    MEASURED,
    SENSOR_LAYOUT,
    CALIBRATION_ATTRS,
    MEASURED_ATTRS,
    MeasurementError,
    check_attrs,
    check_calibration,
    check_measured,
    check_present,
    check_same_sensor,
)
from schemas.world import WorldConfig
from stages.common import concat_offsets, scene_config, session_times, simulate

ORACLE_KEYS = ("prob", "force", "wrench")


# ---------------------------------------------------------------------------------------- worlds
def load_world(name_or_path: str, root: Path) -> WorldConfig:
    """A world by name (worlds/NAME.yaml) or by path, validated; errors name the file and the key."""
    path = Path(name_or_path)
    if path.suffix not in {".yaml", ".yml"}:
        path = root / "worlds" / f"{name_or_path}.yaml"
    elif not path.is_absolute():
        path = root / path
    if not path.is_file():
        known = sorted(p.stem for p in (root / "worlds").glob("*.yaml"))
        raise ParamsError(f"measure.world: expected a world name ({', '.join(known)}) or a YAML path, found {name_or_path!r}")
    return validate_document(read_yaml(path), WorldConfig, str(path))


@dataclass
class Recording:
    """Arrays and attrs of the three measurement artifacts, ready for the writer."""

    measured: dict[str, np.ndarray]
    measured_attrs: dict[str, Any]
    calibration: dict[str, np.ndarray]
    calibration_attrs: dict[str, Any]
    oracle: dict[str, np.ndarray] = field(default_factory=dict)


def _world_tools(world: WorldConfig) -> list[ToolGeometry]:
    tp = world.tool_params
    order = [c for c in CATEGORIES for _ in range(world.tools.get(c, 0))]
    requests = [
        ToolRequest(c, getattr(tp, c).model_dump(), getattr(tp.density, c), tp.grasp_fraction, tp.points,
                    tp.dense_samples, item_rng(world.seed, "world-tools", i))
        for i, c in enumerate(order)
    ]
    return map_items(generate_tool, requests, label="world tools")


def _world_plan(world: WorldConfig, tools: list[ToolGeometry], cfg: SceneConfig) -> list[tuple[int, EpisodeSpec]]:
    plan = []
    for i, tool in enumerate(tools):
        eps = world.episodes.get(tool.category)  # type: ignore[call-overload]
        for h in eps.heights if eps else ():
            for _ in range(eps.per_height):
                rng = item_rng(world.seed, "world-episodes", len(plan))
                plan.append((i, draw_episode(tool.category, tool, draw_environment(tool.category, (h,), rng), rng, cfg)))
    return plan


def _sense(item: tuple[EpisodeRecord, np.ndarray, np.random.Generator], effects: list) -> np.ndarray:
    record, session_t, rng = item
    state = SensorState(t=record.t, session_time=session_t, pressure=record.pressure, traction=record.traction,
                        slip_velocity=record.slip_velocity, phase=record.phase, pad=record.pad, rng=rng)
    return measured_markers(state, effects)


def _oracle(item: tuple[EpisodeGeometry, EpisodeContacts], prob: dict, force: dict) -> tuple[np.ndarray, np.ndarray]:
    geo, contacts = item
    return episode_probabilities(geo, **prob)[0], episode_forces(geo, contacts, **force)[0]


def build_world(world: WorldConfig, label_prob: dict, label_force: dict) -> Recording:
    """Run a world end to end: tools, episodes, its sensor, observations, oracle labels, calibration."""
    cfg = scene_config(world.scene)
    tools = _world_tools(world)
    plan = _world_plan(world, tools, cfg)
    if not plan:
        raise ParamsError(f"world {world.name}: no episodes (check its tools and episodes sections)")
    records = map_items(simulate, [(tools[i], s) for i, s in plan], label="world episodes", cfg=cfg)
    frames = np.array([r.n_frames for r in records])
    session = session_times(records, cfg.record_hz)
    try:
        effects = world_effects([e.model_dump() for e in world.hidden_effects], world.gain_error,
                                world.noise.sigma, world.noise.dropout)
    except EffectError as exc:
        raise ParamsError(f"world {world.name}: {exc}") from None
    markers = map_items(_sense, [(r, st, item_rng(world.seed, "world-sensor", e))
                                 for e, (r, st) in enumerate(zip(records, session, strict=True))],
                        label="world sensor", effects=effects)
    geos = [
        (EpisodeGeometry(tools[i].points, r.tool_pose, s.environment.to_vector()),
         EpisodeContacts(r.contact_offsets, r.contact_pos_world, r.contact_normal, r.contact_normal_force))
        for (i, s), r in zip(plan, records, strict=True)
    ]
    oracle = map_items(_oracle, geos, label="world oracle", prob=label_prob, force=label_force)

    obs_rng = item_rng(world.seed, "world-observation", 0)
    points = [observe_points(t.points, world.observation.tool_point_noise, obs_rng) for t in tools]
    table = [observe_table(s.environment.table_z, world.observation.table_height_error, obs_rng) for _, s in plan]
    ep_tool = np.array([i for i, _ in plan])
    measured = {
        "t": np.concatenate(session),
        "episode": np.repeat(np.arange(len(plan)), frames),
        "tool": np.repeat(ep_tool, frames),
        "hand_pose": np.concatenate([r.hand_pose for r in records]),
        "tool_pose": np.concatenate([r.tool_pose for r in records]),
        "command_pose": np.concatenate([r.target_pose for r in records]),
        "markers": np.concatenate(markers),
        "table_z": np.repeat(table, frames),
        "frame_offsets": np.concatenate([[0], np.cumsum(frames)]),
        "episode_tool": ep_tool,
        "grasp_half_gap": np.array([r.pad.half_gap for r in records]),
        "tool_category": np.array([CATEGORIES.index(t.category) for t in tools]),
        "tool_points": np.stack(points),
        "tool_normals": np.stack([t.normals for t in tools]),
        "vertices": np.concatenate([t.vertices for t in tools]),
        "vertex_offsets": concat_offsets([np.array([0, len(t.vertices)]) for t in tools]),
        "faces": np.concatenate([t.faces for t in tools]),
        "face_offsets": concat_offsets([np.array([0, len(t.faces)]) for t in tools]),
    }
    sensor_model = nominal_sensor_model(world.sensor_model.stiffness, world.sensor_model.normal_ratio)
    rig = {"kind": "synthetic world", "world": world.name, "description": world.description}
    measured_attrs = {"format_version": FORMAT_VERSION, "sensor_layout": SENSOR_LAYOUT, "sensor_model": sensor_model,
                      "rig": rig, "category_names": list(CATEGORIES)}

    pr = world.calibration
    protocol = Protocol(pr.block_mass, pr.weights, pr.frames_per_level, pr.ramp_frames, pr.record_hz)
    calibration = calibration_recording(protocol, calibration_pad(cfg.ranges, pr.block_half_gap), effects,
                                        item_rng(world.seed, "world-calibration", 0))
    calibration_attrs = {"format_version": FORMAT_VERSION, "sensor_layout": SENSOR_LAYOUT, "sensor_model": sensor_model,
                         "block": {**pr.model_dump(mode="json"), "mass": pr.block_mass, "grasp_half_gap": pr.block_half_gap}}
    oracle_arrays = {
        "prob": np.concatenate([o[0] for o in oracle]),
        "force": np.concatenate([o[1] for o in oracle]),
        "wrench": np.concatenate([r.wrench for r in records]),
    }
    return Recording(measured, measured_attrs, calibration, calibration_attrs, oracle_arrays)


# ---------------------------------------------------------------------------------------- import
MANIFEST = "manifest.json"
MANIFEST_FORMAT = "scf-recording-manifest"
MANIFEST_MAX_BYTES = 16 * 2**20  # ~100k files; a larger manifest is not one we wrote


def _safe_tree(root: Path) -> None:
    """Refuse a recording that reaches outside its directory: symlinks anywhere, or paths escaping it."""
    real_root = root.resolve()
    for p in [root, *sorted(root.rglob("*"))]:
        if p.is_symlink():
            raise SchemaError(f"{p}: symlinks are refused in a recording (it must be self-contained)")
        if not p.resolve().is_relative_to(real_root):
            raise SchemaError(f"{p}: path escapes the recording directory {root}")


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(2**20), b""):
            h.update(block)
    return h.hexdigest()


def recording_files(directory: Path) -> list[str]:
    """Every file of the two groups, as sorted posix paths relative to the recording directory."""
    return sorted(p.relative_to(directory).as_posix() for name in ("measured.zarr", "calibration.zarr")
                  for p in (directory / name).rglob("*") if p.is_file())


def write_manifest(directory: Path) -> Path:
    """manifest.json: the sha256 of every file of the recording (what import verifies)."""
    doc = {"format": MANIFEST_FORMAT, "format_version": FORMAT_VERSION, "algorithm": "sha256",
           "files": {f: _file_sha256(directory / f) for f in recording_files(directory)}}
    path = directory / MANIFEST
    path.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return path


def verify_manifest(directory: Path) -> bool:
    """Check every file against manifest.json (missing, extra or changed files are refused); False if none."""
    path = directory / MANIFEST
    if not path.exists():
        return False
    where = f"{path}"
    if not path.is_file() or path.stat().st_size > MANIFEST_MAX_BYTES:
        raise SchemaError(f"{where}: expected a JSON file below {MANIFEST_MAX_BYTES // 2**20} MiB, found "
                          f"{'a directory' if path.is_dir() else f'{path.stat().st_size} bytes'}")
    try:
        doc = json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise SchemaError(f"{where}: expected JSON, found invalid ({str(exc)[:120]})") from None
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or doc.get("algorithm") != "sha256" \
            or not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        raise SchemaError(f"{where}: expected format {MANIFEST_FORMAT!r}, algorithm 'sha256' and a files mapping, "
                          f"found keys {sorted(doc)[:8] if isinstance(doc, dict) else type(doc).__name__}")
    present = recording_files(directory)
    missing = sorted(set(files) - set(present))
    if missing:
        raise SchemaError(f"{directory / missing[0]}: expected by {MANIFEST}, found missing ({len(missing)} files missing; "
                          "a deleted chunk would read as zeros)")
    extra = sorted(set(present) - set(files))
    if extra:
        raise SchemaError(f"{directory / extra[0]}: expected only the files listed in {MANIFEST}, found an unlisted "
                          f"file ({len(extra)} in all)")
    for name in present:
        got = _file_sha256(directory / name)
        if got != files[name]:
            raise SchemaError(f"{directory / name}: expected sha256 {files[name][:16]}… from {MANIFEST}, found "
                              f"{got[:16]}… (the file changed after export: corrupt or edited)")
    return True


def read_recording(directory: Path) -> Recording:
    """Validate a recording directory (both groups) completely and return its arrays."""
    if ".." in Path(directory).parts:
        raise SchemaError(f"measure.path: expected a directory without '..' components, found {directory}")
    directory = Path(directory)
    if not directory.is_dir():
        raise SchemaError(f"measure.path: expected a recording directory, found {directory} (missing)")
    _safe_tree(directory)
    for p in sorted(directory.rglob("*")):
        if p.is_file() and p.stat().st_size == 0:  # no zarr chunk or metadata is empty; zarr would read zeros
            raise SchemaError(f"{p}: expected a non-empty chunk file, found 0 bytes (truncated)")
    extra_top = sorted(p.name for p in directory.iterdir() if p.name not in {"measured.zarr", "calibration.zarr", MANIFEST})
    if not verify_manifest(directory):
        warn(f"{directory}: no {MANIFEST}; the recording's files cannot be checked for corruption "
             "(`scf world export` writes one; a rig's exporter should too)")
    out: dict[str, tuple[dict[str, np.ndarray], dict[str, Any]]] = {}
    for name, spec in (("measured", MEASURED), ("calibration", CALIBRATION)):
        path = directory / f"{name}.zarr"
        art = open_artifact(path, spec)
        try:
            extra = sorted(set(art.group.array_keys()) - set(spec.arrays)) + sorted(set(art.group.group_keys()))
        except Exception as exc:  # noqa: BLE001 - a member whose metadata zarr cannot parse
            raise SchemaError(f"{path}: expected readable members, found {type(exc).__name__}: {str(exc)[:200]}") from None
        if extra:
            raise SchemaError(f"{path}: unexpected arrays or groups {extra} (the format has {', '.join(spec.arrays)})")
        present = {k for k in spec.arrays if k in art}
        try:
            check_present(name, present)
        except MeasurementError as exc:
            raise SchemaError(str(exc)) from None
        check_declared_sizes(art)
        arrays = {}
        for k in sorted(present):
            try:
                arrays[k] = art.numpy(k)
            except Exception as exc:  # noqa: BLE001 - truncated shard, corrupt index, codec failure
                raise SchemaError(f"{path}: {name}.{k}: expected readable chunks, found {type(exc).__name__}: "
                                  f"{' '.join(str(exc).split())[:200]}") from None
            check_values(f"{name}.{k}", spec.arrays[k], arrays[k])  # before any rule that reads the values
        attrs = {k: v for k, v in art.attrs.items() if k != "scf"}
        out[name] = (arrays, attrs)
    if extra_top:
        warn(f"{directory}: ignoring {', '.join(extra_top[:5])} (not part of the format)")
    return Recording(out["measured"][0], out["measured"][1], out["calibration"][0], out["calibration"][1])


# ---------------------------------------------------------------------------------------- writing
def write_group(w: ArtifactWriter, arrays: dict[str, np.ndarray], attrs: dict[str, Any]) -> None:
    for name, values in arrays.items():
        w.write(name, values)
    w.set_attrs(**attrs)


def check_recording(rec: Recording) -> None:
    """Every rule of docs/measurement-format.md that the array specs cannot express; SchemaError on the first."""
    try:
        check_attrs("measured", rec.measured_attrs, MEASURED_ATTRS)
        check_attrs("calibration", rec.calibration_attrs, CALIBRATION_ATTRS)
        check_same_sensor(rec.measured_attrs, rec.calibration_attrs)
        check_present("measured", set(rec.measured))
        check_measured(rec.measured.__getitem__, rec.measured_attrs, set(rec.measured))
        check_calibration(rec.calibration.__getitem__)
    except MeasurementError as exc:
        raise SchemaError(str(exc)) from None
    except KeyError as exc:
        raise SchemaError(f"recording: missing array {exc}") from None


def export_recording(rec: Recording, out: Path) -> list[Path]:
    """Write a recording in the import format (no oracle): out/measured.zarr, out/calibration.zarr, and
    out/manifest.json with every file's sha256.

    Built beside `out` and renamed into place, so an interrupted export leaves no half recording; an
    existing `out` is never overwritten.
    """
    check_recording(rec)
    if out.exists():
        raise UserError(f"--out: expected a new directory, found {out} (it exists; remove it or choose another)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        for name, spec, arrays, attrs in (("measured", MEASURED, rec.measured, rec.measured_attrs),
                                          ("calibration", CALIBRATION, rec.calibration, rec.calibration_attrs)):
            w = ArtifactWriter(tmp / f"{name}.zarr", spec)
            write_group(w, arrays, attrs)
            w.finalize({"exported_by": "scf world export"})
        write_manifest(tmp)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out / "measured.zarr", out / "calibration.zarr", out / MANIFEST]


def drop_empty_episodes(rec: Recording) -> Recording:
    """The recording without its zero-frame episodes, the rest renumbered in order (frames untouched)."""
    m = dict(rec.measured)
    off = m["frame_offsets"]
    keep = np.diff(off) > 0
    m["frame_offsets"] = np.concatenate([off[:1], off[1:][keep]]).astype(off.dtype)
    m["episode_tool"], m["grasp_half_gap"] = m["episode_tool"][keep], m["grasp_half_gap"][keep]
    m["episode"] = np.repeat(np.arange(int(keep.sum()), dtype=m["episode"].dtype), np.diff(m["frame_offsets"]))
    return Recording(m, rec.measured_attrs, rec.calibration, rec.calibration_attrs, rec.oracle)


def run(ctx: StageContext) -> None:
    p = ctx.section
    if p.source == "import":
        rec = read_recording(Path(p.path) if Path(p.path).is_absolute() else ctx.root / p.path)
    else:
        world = load_world(p.world, ctx.root)
        rec = build_world(world, ctx.params.label_prob.model_dump(), ctx.params.label_force.model_dump())
    check_recording(rec)
    empty = np.flatnonzero(np.diff(rec.measured["frame_offsets"]) == 0).tolist()
    if empty:  # legal (a trial the rig aborted): dropped here, once, so no later stage meets one; said so
        warn(f"measure: skipping {len(empty)} empty episode(s) of the recording: {empty[:10]} "
             "(the others are renumbered; the provenance lists the skipped ones)")
        ctx.note("empty_episodes", empty)
        rec = drop_empty_episodes(rec)
    write_group(ctx.writer("measured"), rec.measured, rec.measured_attrs)
    write_group(ctx.writer("calibration_recording"), rec.calibration, rec.calibration_attrs)
    # an imported recording has no truth: its oracle is empty and says so, never a stale world's
    w = ctx.writer("oracle")
    n_points = rec.measured["tool_points"].shape[1]
    empty = {"prob": np.zeros((0, n_points)), "force": np.zeros((0, n_points, 3)), "wrench": np.zeros((0, 6))}
    for name in ORACLE_KEYS:
        w.write(name, rec.oracle.get(name, empty[name]))
    w.set_attrs(available=bool(rec.oracle), source=p.source)
