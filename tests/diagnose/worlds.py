"""Diagnose on pipeline worlds: the simulator's episodes (pybullet), a world's hidden effects, the real replay.

The hidden worlds of `hidden.py` are written apart from the simulator; a user meets diagnose on a recording,
or on a world run by `measure` and replayed by `replay`. This runs exactly that path, outside DVC: a world
YAML (worlds/clean.yaml by default, with `hidden_effects`, `seed` and `tools` replaced), the default params,
the stages `measure` and `replay` in a scratch root, then the engine on the episodes the `diagnose` stage
would read. The episodes are cached (npz) by the world's content, so a second diagnosis of the same world
(another engine revision) costs the diagnosis alone.

    python -m tests.diagnose.worlds --mu 0.4 --seed 101 --seed 202
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
CACHE = Path(os.environ.get("SCF_WORLD_CACHE", Path(tempfile.gettempdir()) / "scf-diagnose-worlds"))
#: tool sets of the sweep's pipeline worlds: the clean world's, scrapers only, crayons and peelers
TOOL_SETS: dict[str, dict[str, Any]] = {
    "mixed": {
        "tools": {"scraper": 2, "crayon": 2, "peeler": 1},
        "episodes": {
            "scraper": {"heights": [0.0, 0.02, 0.04, 0.01, 0.03]},
            "crayon": {"heights": [0.0, 0.02]},
            "peeler": {"heights": [0.0]},
        },
    },
    "scrapers": {"tools": {"scraper": 3}, "episodes": {"scraper": {"heights": [0.0, 0.015, 0.03, 0.045]}}},
    "crayons-peelers": {
        "tools": {"crayon": 3, "peeler": 2},
        "episodes": {"crayon": {"heights": [0.0, 0.01, 0.02]}, "peeler": {"heights": [0.0, 0.02]}},
    },
}
#: the clean world's tools with every episode's pads at the model's (the middle of the default scene ranges,
#: what replay assumes) instead of drawn per episode: what partial slip's fit gains when the replay's forces
#: are the world's (docs/diagnose.md)
TOOL_SETS["mixed-model-pads"] = {
    **TOOL_SETS["mixed"],
    "scene": {"ranges": {"normal_ratio": [4.0, 4.0], "preload": [3.5, 3.5]}},
}


def world_doc(
    hidden: Sequence[Mapping[str, Any]], seed: int, tools: str = "mixed", base: str = "clean"
) -> dict[str, Any]:
    """worlds/BASE.yaml with its hidden effects, seed and tool set replaced (every other field kept)."""
    from pipeline.params import read_yaml

    doc = dict(read_yaml(REPO / "worlds" / f"{base}.yaml"))
    doc.update(
        {
            "name": f"{base}-{tools}-s{seed}",
            "seed": int(seed),
            **TOOL_SETS[tools],
            "hidden_effects": [{"name": n, "params": dict(p)} for n, p in hidden],
        }
    )
    return doc


def _key(doc: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _run_stages(doc: Mapping[str, Any], root: Path) -> None:
    from ruamel.yaml import YAML

    from pipeline.context import run_stage
    from schemas.params import Params

    yaml = YAML(typ="safe")
    (root / "worlds").mkdir(parents=True, exist_ok=True)
    with (root / "worlds" / "w.yaml").open("w") as fh:
        yaml.dump(json.loads(json.dumps(doc)), fh)
    params = Params().model_dump(mode="json")  # the default params
    params["measure"]["world"] = str(root / "worlds" / "w.yaml")
    with (root / "params.yaml").open("w") as fh:
        yaml.dump(params, fh)
    old = os.environ.get("SCF_DASK_ADDRESS")
    os.environ["SCF_DASK_ADDRESS"] = "sync"
    try:
        for stage in ("measure", "replay"):
            run_stage(stage, "params.yaml", root=root)
    finally:
        if old is None:
            os.environ.pop("SCF_DASK_ADDRESS", None)
        else:
            os.environ["SCF_DASK_ADDRESS"] = old


def _stage_episodes(root: Path) -> list[Any]:
    """The episodes `stages.diagnose.episodes` reads from measured.zarr and replay.zarr."""
    from pipeline.context import StageContext
    from pipeline.params import load_params
    from pipeline.registry import get_stage
    from stages.diagnose import episodes

    stage = get_stage("diagnose")
    ctx = StageContext(
        stage=stage,
        params=load_params(root / "params.yaml"),
        params_path=root / "params.yaml",
        root=root,
        staging=None,
        streams=stage.rng_streams(),
    )
    try:
        m = ctx.read("measured")
        rngs = [ctx.rng(e) for e in range(len(m.numpy("frame_offsets")) - 1)]  # as the stage's run() draws them
        return episodes(m, ctx.read("replay"), rngs)
    finally:
        ctx.unpin()


def _save(path: Path, eps: Sequence[Any]) -> None:
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, e in enumerate(eps):
        s = e.state
        meta.append({"category": e.category, "name": e.name, "pad": dataclasses.asdict(s.pad)})
        arrays[f"{i}_measured"] = e.measured
        for k in ("t", "session_time", "pressure", "traction", "slip_velocity", "phase"):
            arrays[f"{i}_{k}"] = np.asarray(getattr(s, k))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
    tmp.replace(path)


def _load(path: Path) -> list[Any]:
    from physics.diagnose import Episode
    from physics.pads import PadModel
    from physics.sensor_state import SensorState

    z = np.load(path)
    meta = json.loads(str(z["meta"]))
    out = []
    for i, m in enumerate(meta):
        state = SensorState(
            t=z[f"{i}_t"],
            session_time=z[f"{i}_session_time"],
            pressure=z[f"{i}_pressure"],
            traction=z[f"{i}_traction"],
            slip_velocity=z[f"{i}_slip_velocity"],
            phase=z[f"{i}_phase"],
            pad=PadModel(**m["pad"]),
            rng=np.random.default_rng(i),
        )
        out.append(Episode(state, z[f"{i}_measured"], category=m["category"], name=m["name"]))
    return out


def pad_spread() -> Any:
    """The replay's pad spread on the default params (what the diagnose stage passes the engine)."""
    from schemas.params import Params
    from stages.diagnose import pad_spread as of_params

    return of_params(Params())


def world_episodes(doc: Mapping[str, Any]) -> list[Any]:
    """The diagnose stage's episodes of a world (measure + replay on the default params), cached by content."""
    path = CACHE / f"{_key(doc)}.npz"
    if path.is_file():
        return _load(path)
    with tempfile.TemporaryDirectory(prefix="scf-world-") as tmp:
        root = Path(tmp)
        _run_stages(doc, root)
        eps = _stage_episodes(root)
    _save(path, eps)
    return _load(path)  # the same arrays either way (a cached run and a fresh one diagnose alike)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.diagnose.worlds", description=__doc__.split("\n")[0])
    ap.add_argument("--mu", type=float, default=0.4)
    ap.add_argument("--seed", type=int, action="append")
    ap.add_argument("--tools", default="mixed", choices=sorted(TOOL_SETS))
    ap.add_argument(
        "--nominal-pads", action="store_true", help="diagnose without the pad nuisance (the replay's pads as the rig's)"
    )
    args = ap.parse_args(argv)
    from tests.diagnose.sweep import diagnose

    for seed in args.seed or [101, 202]:
        t0 = time.perf_counter()
        doc = world_doc([("partial-slip", {"mu": args.mu})], seed, args.tools)
        eps = world_episodes(doc)
        t1 = time.perf_counter()
        res = diagnose(eps, pads=None if args.nominal_pads else pad_spread())
        h = res["heldout_rmse"]
        print(
            f"seed {seed}: accepted {res['accepted']} ambiguous {res['ambiguous']} "
            f"final {h['final'] / h['noise_floor']:.2f}x, "
            f"{h['model'] / h['noise_floor']:.2f}x floor; unexplained {res['unexplained']['flag']} "
            f"(world {t1 - t0:.0f} s, diagnose {time.perf_counter() - t1:.0f} s)"
        )
        for c in res["candidates"][:4]:
            print(
                f"   {c['name']:13s} {c['verdict']:9s} gain {c['heldout_gain']:.3f} p {c['p_value']:.2g} {c['params']}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
