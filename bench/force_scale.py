"""Force-label scales of a run: python -m bench.force_scale [ROOT]  (ROOT: a project root, default the cwd).

Not a throughput benchmark (not in `python -m bench`): it reads a run's artifacts and prints, as JSON,
how the three kinds of force labels compare (paper erratum 4, docs/paper-errata.md):

- sim (artifacts/sim/label_force.zarr): frames with a positive manifold normal force; `total_ratio` is
  ‖Σ_i f_i‖ / ‖Σ_j F_j n_j‖ per frame, recomputed from the stored forces and the dynamics' contacts
  (physics.force_labels.frame_totals), and `stored_ratio` label_normal_total / manifold_normal_total as stored;
- real (artifacts/real/labels.zarr, the SOCP pseudo-labels): frames the heuristic calls in contact
  whose SOCP is valid (in_contact & valid);
- oracle (artifacts/real/oracle.zarr, the world's own sim labels): frames with any nonzero label, and
  the real frames above (`on_real_frames`), where `real_over_oracle_total` compares the two frame by frame.

`mean_f2` is the mean of |f_i|² in N² over all 256 tool points of those frames (points without force
count as 0); `median_total` the median per-frame ‖Σ_i f_i‖ in N.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _summary(force: np.ndarray, frames: np.ndarray) -> dict[str, Any]:
    f = force[frames].astype(np.float64)
    totals = np.linalg.norm(f.sum(axis=1), axis=1)
    if not frames.any():
        return {"frames": 0, "mean_f2": None, "median_total": None}
    return {
        "frames": int(frames.sum()),
        "mean_f2": float(np.mean(np.sum(f * f, axis=-1))),
        "median_total": float(np.median(totals)),
    }


def _quantiles(x: np.ndarray) -> dict[str, float]:
    return dict(
        zip(("p5", "p25", "median", "p75", "p95"), map(float, np.percentile(x, [5, 25, 50, 75, 95])), strict=True)
    )


def force_scales(root: Path) -> dict[str, Any]:
    from physics.force_labels import frame_totals
    from pipeline.registry import artifact
    from pipeline.store import open_artifact

    def read(key: str) -> Any:
        ref = artifact(key)
        return open_artifact(root / ref.path, ref.spec)

    lf, dyn = read("label_force"), read("dynamics")
    force = lf.numpy("force")
    contact_force = dyn.numpy("contact_normal") * dyn.numpy("contact_normal_force")[:, None]
    manifold, label = frame_totals(force, contact_force, dyn.numpy("contact_offsets"))
    sim = manifold > 0
    stored = lf.numpy("label_normal_total")[sim] / lf.numpy("manifold_normal_total")[sim]
    out: dict[str, Any] = {
        "sim": {
            **_summary(force, sim),
            "total_ratio": _quantiles(label[sim] / manifold[sim]),
            "stored_ratio": _quantiles(stored),
        }
    }
    real_art, oracle_art = read("real_labels"), read("oracle")
    real_force, oracle_force = real_art.numpy("force"), oracle_art.numpy("force")
    solved = real_art.numpy("in_contact").astype(bool) & real_art.numpy("valid").astype(bool)
    labelled = np.any(oracle_force != 0, axis=(1, 2))
    out["real"] = _summary(real_force, solved)
    out["oracle"] = {**_summary(oracle_force, labelled), "on_real_frames": _summary(oracle_force, solved)}
    both = solved & labelled
    ratio = np.linalg.norm(real_force[both].astype(np.float64).sum(1), axis=1) / np.linalg.norm(
        oracle_force[both].astype(np.float64).sum(1), axis=1
    )
    out["real_over_oracle_total"] = {"frames": int(both.sum()), **_quantiles(ratio)}
    out["sim_over_real_mean_f2"] = out["sim"]["mean_f2"] / out["real"]["mean_f2"]
    return out


if __name__ == "__main__":
    print(json.dumps(force_scales(Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()), indent=1))
