"""Every data artifact of the tiny config is byte-identical to the recorded hashes (tests/data/tiny_bytes.json).

The record holds the sha256 of every chunk and array metadata file the data stages write (tools to
label-real), and of each group's attributes and calibration.json without their provenance `scf` (which
names the world file by its absolute path and hashes inputs that do, so it depends on the checkout). A
refactoring must leave it as it is; a change that means to move bytes records them anew:

    python -c "from tests.integration.test_bytes import record; record()"

(on the machine kind the CI runs on: pybullet, Open3D and numba round the last bits per CPU family).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from tests.conftest import REPO

RECORD = REPO / "tests" / "data" / "tiny_bytes.json"
GROUPS = ("tools.zarr", "sim/dynamics.zarr", "sim/tactile.zarr", "sim/label_prob.zarr", "sim/label_force.zarr",
          "real/measured.zarr", "real/calibration.zarr", "real/oracle.zarr", "real/labels.zarr")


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


def test_the_tiny_pipeline_writes_the_recorded_bytes(tiny_pipeline: Path) -> None:
    want = json.loads(RECORD.read_text())
    got = hashes(tiny_pipeline)
    assert sorted(got) == sorted(want), f"files differ: {sorted(set(got) ^ set(want))[:10]}"
    changed = sorted(k for k in want if got[k] != want[k])
    assert not changed, f"{len(changed)} of {len(want)} files changed bytes, e.g. {changed[:5]}"


def record() -> None:
    """Run the data stages on the tiny config in a temporary root and write their hashes to the record."""
    import tempfile

    from tests.conftest import _run_tiny

    stages = ("tools", "simulate", "tactile", "label-prob", "label-force", "measure", "calibrate", "label-real")
    with tempfile.TemporaryDirectory() as tmp:
        RECORD.write_text(json.dumps(hashes(_run_tiny(Path(tmp), stages)), indent=1, sort_keys=True) + "\n")
