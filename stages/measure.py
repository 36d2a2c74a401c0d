"""Stage `measure`: real measurements from a recording directory (`import`) or a synthetic world.

Both sources end in the same writer calls, so `scf world export` + `source: import` reproduces
`source: world` array for array. The world itself is physics/world.py, loaded and run by stages/worlds.py;
the import format stages/recording.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.context import StageContext
from pipeline.errors import warn
from schemas.params import MeasureParams
from stages.recording import check_recording, drop_empty_episodes, read_recording, write_group
from stages.worlds import load_world, measure_world

ORACLE_KEYS = ("prob", "force", "wrench", "tool_part")


def run(ctx: StageContext) -> None:
    p = ctx.section_as(MeasureParams)
    if p.source == "import":
        rec = read_recording(Path(p.path) if Path(p.path).is_absolute() else ctx.root / p.path)
    else:
        world = load_world(p.world, ctx.root)
        if p.world_seed is not None:
            world = world.model_copy(update={"seed": p.world_seed})
        rec = measure_world(world, ctx.params.label_prob, ctx.params.label_force)
        if rec.left_out:  # the simulator jammed the tool (physics.plausibility): not a rig's trial, said so
            warn(
                f"measure: world {world.name}: {len(rec.left_out)} planned episode(s) left out, the simulator jammed "
                f"the tool in the pads: {rec.left_out} (planned index: reasons; docs/decisions.md #50)"
            )
            ctx.note("implausible_world_episodes", {str(k): v for k, v in rec.left_out.items()})
        if rec.redrawn:
            print(
                f"measure: world {world.name}: {len(rec.redrawn)} planned episode(s) redrawn after the simulator "
                f"jammed the tool (planned index: redraws): {rec.redrawn}"
            )
            ctx.note("redrawn_world_episodes", {str(k): v for k, v in rec.redrawn.items()})
    check_recording(rec)
    empty = np.flatnonzero(np.diff(rec.measured["frame_offsets"]) == 0).tolist()
    if empty:  # legal (a trial the rig aborted): dropped here, once, so no later stage meets one; said so
        warn(
            f"measure: skipping {len(empty)} empty episode(s) of the recording: {empty[:10]} "
            "(the others are renumbered; the provenance lists the skipped ones)"
        )
        ctx.note("empty_episodes", empty)
        rec = drop_empty_episodes(rec)
    write_group(ctx.writer("measured"), rec.measured, rec.measured_attrs)
    write_group(ctx.writer("calibration_recording"), rec.calibration, rec.calibration_attrs)
    # an imported recording has no truth: its oracle is empty and says so, never a stale world's
    w = ctx.writer("oracle")
    n_points = rec.measured["tool_points"].shape[1]
    empty = {
        "prob": np.zeros((0, n_points)),
        "force": np.zeros((0, n_points, 3)),
        "wrench": np.zeros((0, 6)),
        "tool_part": np.zeros((0, n_points), dtype=np.int8),
    }
    for name in ORACLE_KEYS:
        w.write(name, rec.oracle.get(name, empty[name]))
    w.set_attrs(available=bool(rec.oracle), source=p.source)
