"""Stage `measure`: real measurements from a recording directory (`import`) or a synthetic world.

Both sources end in the same writer calls, so `scf world export` + `source: import` reproduces
`source: world` array for array. The world itself is physics/world.py; the import format stages/recording.py.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from physics.world import Recording, Runner, WorldError, build_world
from pipeline.context import StageContext
from pipeline.errors import ParamsError, warn
from pipeline.params import read_yaml, validate_document
from pipeline.runtime import item_rng, map_items
from schemas.world import WorldConfig
from stages.common import scene_config, simulate
from stages.recording import check_recording, drop_empty_episodes, read_recording, write_group
from schemas.params import MeasureParams

ORACLE_KEYS = ("prob", "force", "wrench", "tool_part")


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


def measure_world(world: WorldConfig, label_prob: dict, label_force: dict) -> Recording:
    """`physics.world.build_world` run by the engine: items mapped on dask, every random stream drawn from the
    world's own seed, the stage's simulator (it names an unstable episode)."""
    run = Runner(map=map_items, rng=functools.partial(item_rng, world.seed), simulate=simulate)
    try:
        return build_world(world, scene_config(world.scene), label_prob, label_force, run)
    except WorldError as exc:
        raise ParamsError(str(exc)) from None


def run(ctx: StageContext) -> None:
    p = ctx.section_as(MeasureParams)
    if p.source == "import":
        rec = read_recording(Path(p.path) if Path(p.path).is_absolute() else ctx.root / p.path)
    else:
        world = load_world(p.world, ctx.root)
        rec = measure_world(world, ctx.params.label_prob.model_dump(), ctx.params.label_force.model_dump())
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
    empty = {"prob": np.zeros((0, n_points)), "force": np.zeros((0, n_points, 3)), "wrench": np.zeros((0, 6)),
             "tool_part": np.zeros((0, n_points), dtype=np.int8)}
    for name in ORACLE_KEYS:
        w.write(name, rec.oracle.get(name, empty[name]))
    w.set_attrs(available=bool(rec.oracle), source=p.source)
