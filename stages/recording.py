"""Recordings in the import format (docs/measurement-format.md): read and validated completely, checked
against their manifest, written (`scf world export`), and their empty episodes dropped.

A recording is the `physics.world.Recording` of its two groups, measured.zarr and calibration.zarr, with a
manifest.json of every file's sha256.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from physics.world import Recording
from pipeline.errors import SchemaError, UserError, warn
from pipeline.store import ArtifactWriter, check_chunks_present, check_declared_sizes, check_values, open_artifact
from schemas.measurement import (
    CALIBRATION,
    CALIBRATION_ATTRS,
    FORMAT_VERSION,
    MEASURED,
    MEASURED_ATTRS,
    MeasurementError,
    check_attrs,
    check_calibration,
    check_measured,
    check_present,
    check_same_sensor,
)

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
    return sorted(
        p.relative_to(directory).as_posix()
        for name in ("measured.zarr", "calibration.zarr")
        for p in (directory / name).rglob("*")
        if p.is_file()
    )


def write_manifest(directory: Path) -> Path:
    """manifest.json: the sha256 of every file of the recording (what import verifies)."""
    doc = {
        "format": MANIFEST_FORMAT,
        "format_version": FORMAT_VERSION,
        "algorithm": "sha256",
        "files": {f: _file_sha256(directory / f) for f in recording_files(directory)},
    }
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
        raise SchemaError(
            f"{where}: expected a JSON file below {MANIFEST_MAX_BYTES // 2**20} MiB, found "
            f"{'a directory' if path.is_dir() else f'{path.stat().st_size} bytes'}"
        )
    try:
        doc = json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise SchemaError(f"{where}: expected JSON, found invalid ({str(exc)[:120]})") from None
    files = doc.get("files") if isinstance(doc, dict) else None
    if (
        not isinstance(doc, dict)
        or doc.get("format") != MANIFEST_FORMAT
        or doc.get("algorithm") != "sha256"
        or not isinstance(files, dict)
        or not all(isinstance(v, str) for v in files.values())
    ):
        raise SchemaError(
            f"{where}: expected format {MANIFEST_FORMAT!r}, algorithm 'sha256' and a files mapping, "
            f"found keys {sorted(doc)[:8] if isinstance(doc, dict) else type(doc).__name__}"
        )
    present = recording_files(directory)
    missing = sorted(set(files) - set(present))
    if missing:
        raise SchemaError(
            f"{directory / missing[0]}: expected by {MANIFEST}, found missing ({len(missing)} files missing; "
            "a deleted chunk would read as zeros)"
        )
    extra = sorted(set(present) - set(files))
    if extra:
        raise SchemaError(
            f"{directory / extra[0]}: expected only the files listed in {MANIFEST}, found an unlisted "
            f"file ({len(extra)} in all)"
        )
    for name in present:
        got = _file_sha256(directory / name)
        if got != files[name]:
            raise SchemaError(
                f"{directory / name}: expected sha256 {files[name][:16]}… from {MANIFEST}, found "
                f"{got[:16]}… (the file changed after export: corrupt or edited)"
            )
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
    extra_top = sorted(
        p.name for p in directory.iterdir() if p.name not in {"measured.zarr", "calibration.zarr", MANIFEST}
    )
    if not verify_manifest(directory):
        warn(
            f"{directory}: no {MANIFEST}; the recording's files cannot be checked for corruption "
            "(`scf world export` writes one; a rig's exporter should too)"
        )
    out: dict[str, tuple[dict[str, np.ndarray], dict[str, Any]]] = {}
    for name, spec in (("measured", MEASURED), ("calibration", CALIBRATION)):
        path = directory / f"{name}.zarr"
        art = open_artifact(path, spec)
        try:
            extra = sorted(set(art.group.array_keys()) - set(spec.arrays)) + sorted(set(art.group.group_keys()))
        except Exception as exc:  # noqa: BLE001 - a member whose metadata zarr cannot parse
            raise SchemaError(
                f"{path}: expected readable members, found {type(exc).__name__}: {str(exc)[:200]}"
            ) from None
        if extra:
            raise SchemaError(f"{path}: unexpected arrays or groups {extra} (the format has {', '.join(spec.arrays)})")
        present = {k for k in spec.arrays if k in art}
        try:
            check_present(name, present)
        except MeasurementError as exc:
            raise SchemaError(str(exc)) from None
        check_declared_sizes(art)
        check_chunks_present(art)
        arrays = {}
        for k in sorted(present):
            try:
                arrays[k] = art.numpy(k)
            except Exception as exc:  # noqa: BLE001 - truncated shard, corrupt index, codec failure
                raise SchemaError(
                    f"{path}: {name}.{k}: expected readable chunks, found {type(exc).__name__}: "
                    f"{' '.join(str(exc).split())[:200]}"
                ) from None
            check_values(f"{name}.{k}", spec.arrays[k], arrays[k])  # before any rule that reads the values
        attrs = {k: v for k, v in art.attrs.items() if k != "scf"}
        out[name] = (arrays, attrs)
    if extra_top:
        warn(f"{directory}: ignoring {', '.join(extra_top[:5])} (not part of the format)")
    return Recording(out["measured"][0], out["measured"][1], out["calibration"][0], out["calibration"][1])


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
        check_calibration(rec.calibration.__getitem__, int(rec.calibration_attrs["format_version"]))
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
        for name, spec, arrays, attrs in (
            ("measured", MEASURED, rec.measured, rec.measured_attrs),
            ("calibration", CALIBRATION, rec.calibration, rec.calibration_attrs),
        ):
            w = ArtifactWriter(tmp / f"{name}.zarr", spec, every_chunk=True)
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
