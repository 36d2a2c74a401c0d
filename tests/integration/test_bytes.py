"""Every data artifact of the tiny config is byte-identical to the record (tests/data/tiny_bytes.json), on every
x86-64 CPU that runs the pinned code path (pipeline/cpu.py, docs/reproducibility.md).

The record holds the sha256 of every chunk and array metadata file the data stages write (tools to
label-real), and of each group's attributes and calibration.json without their provenance `scf` (which
names the world file by its absolute path and hashes inputs that do, so it depends on the checkout); the
code path it was made on (`pipeline.cpu.family()`); and each array's shape, mean and standard deviation.
On the recorded code path the bytes must match exactly. On another one (a machine whose OPENBLAS_CORETYPE
names other kernels, a CPU without AVX2, another architecture) the bytes move by rounding, and the
pybullet episodes amplify it: there each array's statistics must agree within STAT_TOL of its spread.
A refactoring must leave the record as it is; a change that means to move bytes records them anew:

    python -c "from tests.integration.test_bytes import record; record()"
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from pipeline import cpu
from tests.conftest import REPO

RECORD = REPO / "tests" / "data" / "tiny_bytes.json"
GROUPS = (
    "tools.zarr",
    "sim/dynamics.zarr",
    "sim/tactile.zarr",
    "sim/label_prob.zarr",
    "sim/label_force.zarr",
    "real/measured.zarr",
    "real/calibration.zarr",
    "real/oracle.zarr",
    "real/labels.zarr",
)
DATA_STAGES = ("tools", "simulate", "tactile", "label-prob", "label-force", "measure", "calibrate", "label-real")
# Off the recorded code path: an array's mean and SD within this share of its SD, and the contact manifold's
# row count (one row per pybullet contact point, so it follows the episodes) within MANIFOLD_TOL. Measured
# against the Haswell/X86_V3 record: OpenBLAS's SkylakeX kernels 0.041 of an SD at most and 305 manifold rows
# against 304, numpy's AVX-512 kernels 0.051 (both at sim/dynamics contact_distance, pybullet's penetration
# depths); three times the larger.
STAT_TOL = 0.15
MANIFOLD_TOL = 0.02
MANIFOLD = "sim/dynamics.zarr/contact_"


def _canonical(doc: dict) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def hashes(root: Path) -> dict[str, str]:
    """path (relative to root) -> sha256 of every recorded file of the data stages' outputs under root."""
    out: dict[str, str] = {}
    for group in GROUPS:
        base = root / "artifacts" / group
        for p in sorted(base.rglob("*")):
            if p.is_file() and p != base / "zarr.json":
                out[p.relative_to(root).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
        doc = json.loads((base / "zarr.json").read_text())
        doc.get("attributes", {}).pop("scf", None)
        out[f"artifacts/{group}/zarr.json (without scf)"] = _canonical(doc)
    doc = json.loads((root / "artifacts" / "real" / "calibration.json").read_text())
    doc.pop("scf", None)
    out["artifacts/real/calibration.json (without scf)"] = _canonical(doc)
    return out


def statistics(root: Path) -> dict[str, list]:
    """group/array -> [shape, mean, SD] of every numeric array of the data stages' outputs under root."""
    import numpy as np
    import zarr

    out: dict[str, list] = {}
    for group in GROUPS:
        for name, arr in sorted(zarr.open_group(str(root / "artifacts" / group), mode="r").arrays()):
            a = np.asarray(arr[...])
            if a.dtype.kind in "biuf":
                a = a.astype(np.float64)
                out[f"{group}/{name}"] = [
                    list(a.shape),
                    float(a.mean()) if a.size else 0.0,
                    float(a.std()) if a.size else 0.0,
                ]
    return out


def _stat_mismatches(got: dict[str, list], want: dict[str, list]) -> list[str]:
    bad = []
    for key, (shape, mean, sd) in want.items():
        g_shape, g_mean, g_sd = got[key]
        if key.startswith(MANIFOLD):
            if g_shape[1:] != shape[1:] or abs(g_shape[0] - shape[0]) > MANIFOLD_TOL * max(shape[0], 1):
                bad.append(f"{key}: shape {g_shape}, recorded {shape}")
                continue
        elif g_shape != shape:
            bad.append(f"{key}: shape {g_shape}, recorded {shape}")
            continue
        scale = max(sd, g_sd)
        if scale == 0.0:
            if g_mean != mean:
                bad.append(f"{key}: constant {g_mean}, recorded {mean}")
        elif abs(g_mean - mean) > STAT_TOL * scale or abs(g_sd - sd) > STAT_TOL * scale:
            bad.append(
                f"{key}: mean {g_mean:.6g} SD {g_sd:.6g}, recorded {mean:.6g} {sd:.6g} (tolerance {STAT_TOL} of the SD)"
            )
    return bad


def test_the_tiny_pipeline_writes_the_recorded_bytes(tiny_pipeline: Path) -> None:
    want = json.loads(RECORD.read_text())
    got = hashes(tiny_pipeline)
    assert sorted(got) == sorted(want["files"]), f"files differ: {sorted(set(got) ^ set(want['files']))[:10]}"
    changed = sorted(k for k in want["files"] if got[k] != want["files"][k])
    here = cpu.family()
    if here == want["family"]:
        assert not changed, f"{len(changed)} of {len(want['files'])} files changed bytes, e.g. {changed[:5]}"
        return
    # another code path: the exact hashes hold for the record's one only; the values must still agree
    bad = _stat_mismatches(statistics(tiny_pipeline), want["statistics"])
    assert not bad, f"off the recorded code path ({here} vs {want['family']}): {bad[:5]}"
    if changed:
        warnings.warn(
            f"code path {here} is not the record's {want['family']}: {len(changed)} files have other "
            f"bytes (values within tolerance), e.g. {changed[:3]}",
            stacklevel=1,
        )


def _subprocess_env(**extra: str) -> dict[str, str]:
    """This environment without the pins (the widest code path a caller can ask for), OPENBLAS_* as the machine
    set them, plus `extra`."""
    return {**cpu.unpinned(dict(os.environ)), "SCF_DASK_ADDRESS": "sync", **extra}


_RUN = """
import json, sys
import commands  # the `scf` entry point's first import: it pins the code path
from pathlib import Path
from pipeline import cpu
from tests.conftest import _run_tiny
from tests.integration.test_bytes import DATA_STAGES, hashes
root = _run_tiny(Path(sys.argv[1]), DATA_STAGES)
print(json.dumps({"family": cpu.family(), "hashes": hashes(root)}))
"""


def test_the_entry_point_pins_the_code_path_whatever_the_caller_asks(tiny_pipeline: Path, tmp_path: Path) -> None:
    """The data stages started from an environment with no pins (on an AVX-512 machine: numpy's AVX-512
    kernels, MKL's widest path) write the bytes of this pinned process, because `scf` pins before loading."""
    res = subprocess.run(
        [sys.executable, "-c", _RUN, str(tmp_path)],
        cwd=REPO,
        env=_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["family"] == cpu.family()
    want = hashes(tiny_pipeline)
    changed = sorted(k for k in want if out["hashes"][k] != want[k])
    assert not changed, f"{len(changed)} files differ between the pinned and the unpinned caller: {changed[:5]}"


_PROBE = """
import hashlib, json
from pipeline import cpu
cpu.pin()
import numpy as np
x = np.exp(np.linspace(0.0, 10.0, 10001)) + np.arctan2(np.sin(np.arange(10001.0)), 0.3)
print(json.dumps({"family": cpu.family(), "sha": hashlib.sha256(x.tobytes()).hexdigest()}))
"""


def _probe(**extra: str) -> dict:
    res = subprocess.run(
        [sys.executable, "-c", _PROBE],
        cwd=REPO,
        env=_subprocess_env(**extra),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_the_pin_holds_numpy_at_avx2_and_the_opt_out_releases_it() -> None:
    pinned, native = _probe(), _probe(**{cpu.OPT_OUT: "native"})
    if not cpu.pin({}):  # off x86-64-v3 nothing is pinned (docs/reproducibility.md)
        pytest.skip("this CPU has no x86-64-v3 code path to pin")
    assert "X86_V4" not in pinned["family"]["numpy"].split()
    if "X86_V4" not in native["family"]["numpy"].split():
        assert pinned == native, "no wider numpy path here, so the pin must change nothing"
        pytest.skip("no AVX-512 on this CPU: the pinned and the native numpy paths are one")
    assert pinned["sha"] != native["sha"], "numpy's AVX-512 kernels round these functions differently"


def test_pin_keeps_what_the_machine_or_user_set(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cpu, "_has_v3", lambda: True)
    env = {"OPENBLAS_CORETYPE": "Zen", "MKL_ENABLE_INSTRUCTIONS": "SSE4_2"}
    set_now = cpu.pin(env)
    assert env["OPENBLAS_CORETYPE"] == "Zen" and env["MKL_ENABLE_INSTRUCTIONS"] == "SSE4_2"
    assert set_now == {k: v for k, v in cpu.PINS.items() if k not in ("OPENBLAS_CORETYPE", "MKL_ENABLE_INSTRUCTIONS")}
    assert cpu.pin({cpu.OPT_OUT: "native"}) == {}
    monkeypatch.setattr(cpu, "_has_v3", lambda: False)
    assert cpu.pin({}) == {}


def record() -> None:
    """Run the data stages on the tiny config in a temporary root and write the record (on the pinned path)."""
    import tempfile

    from tests.conftest import _run_tiny

    with tempfile.TemporaryDirectory() as tmp:
        root = _run_tiny(Path(tmp), DATA_STAGES)
        doc = {"family": cpu.family(), "files": hashes(root), "statistics": statistics(root)}
    RECORD.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
