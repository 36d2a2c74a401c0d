"""Stage `diagnose`: measured vs replayed markers — where the model fails and which effect is missing
(docs/design.md 8)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from physics.diagnose import DiagnoseConfig, Diagnosis, Episode, PadSpread
from physics.diagnose import run as diagnose_run
from physics.diagnose.geometry import compare_geometry, contact_gaps, drift_findings
from physics.diagnose.rest import compare_rest, rest_statistics
from physics.pads import PadModel
from physics.sensor_state import LOAD_FIELDS, SensorState
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import map_items
from pipeline.store import Artifact
from report.diagnose_figures import grid_figure, quiver_figure, steps_figure, where_figure
from report.html import standalone_html
from schemas.base import config_from
from schemas.params import DiagnoseParams, Params, ReplayParams
from stages.sensor_setup import replay_filters, sensor_effects


def episodes(m: Artifact, r: Artifact, rngs: list[np.random.Generator]) -> list[Episode]:
    """Every measured episode (measured.zarr `m`) beside the model's sensor state for it (replay.zarr `r`),
    episode e's sensor drawing from rngs[e]."""
    if r.numpy("phase").shape[0] != m.numpy("t").shape[0]:
        raise UserError(
            "artifacts/real/replay.zarr does not match artifacts/real/measured.zarr (frame counts differ); "
            "rerun `scf run stage replay`"
        )
    fields = list(r.attrs["pad_fields"])
    cats = m.attrs["category_names"]
    tool_cat = m.numpy("tool_category")
    ep_tool = m.numpy("episode_tool")
    t, markers = m.numpy("t"), m.numpy("markers")
    arrays = {k: r.numpy(k) for k in LOAD_FIELDS}
    offsets = m.numpy("frame_offsets")
    out = []
    for e in range(len(offsets) - 1):
        frames = slice(int(offsets[e]), int(offsets[e + 1]))
        state = SensorState.of_episode(
            t[frames] - t[frames][0],
            t[frames],
            {k: a[frames] for k, a in arrays.items()},
            PadModel(**dict(zip(fields, r.attrs["pads"][e], strict=True))),
            rngs[e],
        )
        out.append(Episode(state, markers[frames], category=str(cats[int(tool_cat[ep_tool[e]])]), name=f"episode {e}"))
    return out


def pad_spread(params: Params) -> PadSpread:
    """Where the rig's pads may lie per episode: the simulator's ranges, whose middle the replay drives."""
    r = params.scene.ranges
    return PadSpread(tuple(r.normal_ratio), tuple(r.preload))


def rest_check(m: Artifact, dyn: Artifact, tactile: Artifact, scale: float, params: Params) -> dict[str, Any]:
    """The measured rest fields (at the calibration's `scale`, as the contact model reads them by default) against the
    simulator's (physics.diagnose.rest); the remedy is marked applied when the model already reads fields
    relative to the rest (its dotted keys looked up in `params`)."""
    n = params.replay.rest_frames
    sim = rest_statistics(tactile.reader("markers").read, dyn.numpy("frame_offsets"), n)
    measured = rest_statistics(m.reader("markers").read, m.numpy("frame_offsets"), n) * scale
    out = compare_rest(sim, measured)
    out["applied"] = bool(out["remedy"]) and all(_param(params, k) == v for k, v in out["remedy"].items())
    return out


def drift_check(r: Artifact, m: Artifact, p: ReplayParams) -> dict[str, Any]:
    """The recorded pose's in-hand drift replay fitted (replay.in_hand_drift), as the pose error it leaves
    and the geometric randomisation of the same size for sim training (physics.diagnose.geometry)."""
    if not p.in_hand_drift or "drift_rate" not in r.group:
        return {"fitted": False, "remedy": {}}
    return drift_findings(m.numpy("t"), m.numpy("frame_offsets"), r.numpy("drift_rate"), p.rest_frames)


def geometry_check(m: Artifact, dyn: Artifact, tools: Artifact, r: Artifact) -> dict[str, Any]:
    """The recorded tool geometry against the simulator's: contact gaps and one-sided scans
    (physics.diagnose.geometry)."""
    sim_table = dyn.numpy("table_z")[dyn.numpy("episode")]
    sim = contact_gaps(
        tools.numpy("points").astype(float),
        dyn.numpy("tool"),
        dyn.numpy("tool_pose"),
        sim_table,
        dyn.numpy("phase"),
        dyn.numpy("frame_offsets"),
    )
    measured = contact_gaps(
        m.numpy("tool_points").astype(float),
        m.numpy("tool"),
        m.numpy("tool_pose"),
        m.numpy("table_z"),
        r.numpy("phase"),
        m.numpy("frame_offsets"),
    )
    return compare_geometry(sim, measured, tools.numpy("normals").astype(float), m.numpy("tool_normals").astype(float))


def _param(params: Params, dotted: str) -> Any:
    node: Any = params
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def metrics(summary: dict[str, Any]) -> dict[str, float]:
    """Flat numbers for `dvc metrics diff`: RMSEs, the floor, what was accepted, each candidate's gain."""
    h = summary["heldout_rmse"]
    out = {
        "heldout_rmse": h["model"],
        "noise_floor": h["noise_floor"],
        "final_rmse": h["final"],
        "rmse_over_floor": h["model"] / h["noise_floor"] if h["noise_floor"] > 0 else float("inf"),
        "accepted": float(len(summary["accepted"])),
        "unexplained": float(summary["unexplained"]["flag"]),
        "rest_outside": summary["rest"]["statistics"][summary["rest"]["worst"]]["outside"],
    }
    out.update({f"gain.{c['name']}": c["heldout_gain"] for c in summary["candidates"]})
    return out


def write_plots(out: Path, d: Diagnosis, worst: int) -> None:
    """The diagnosis's figures (where, grid, steps, the `worst` episodes' quivers) as HTML and JSON into `out`."""
    s = d.summary
    floor = s["heldout_rmse"]["noise_floor"]
    figures = {
        "where": where_figure(s["where"], floor),
        "grid": grid_figure(s["grid"]),
        "steps": steps_figure(s["steps"], floor),
    }
    for i in s["worst_episodes"][:worst]:
        err = np.mean((d.measured[i] - d.replayed[i]) ** 2, axis=(1, 2, 3))
        k = int(np.argmax(err))
        name = s["episodes"][i]["name"]
        figures[f"quiver-{i}"] = quiver_figure(
            d.measured[i][k], d.replayed[i][k], f"{name} ({s['episodes'][i]['category']}), frame {k}: worst residual"
        )
    for name, fig in figures.items():
        (out / f"{name}.html").write_text(standalone_html(fig, name))
        (out / f"{name}.json").write_text(fig.to_json())


def run(ctx: StageContext) -> None:
    p = ctx.section_as(DiagnoseParams)
    registry, current = sensor_effects(ctx.params.sensor, ctx.params_path)
    cfg = config_from(DiagnoseConfig, p, seed=ctx.seed)
    m, r, dyn = ctx.read("measured"), ctx.read("replay"), ctx.read("dynamics")
    rngs = [ctx.rng(e) for e in range(len(m.numpy("frame_offsets")) - 1)]  # episode e's sensor stream
    try:
        d = diagnose_run(
            episodes(m, r, rngs),
            current,
            registry,
            replay_filters(ctx.params.sensor, ctx.params.replay),
            cfg,
            mapper=map_items,
            pads=pad_spread(ctx.params),
        )
    except ValueError as exc:
        raise UserError(f"diagnose: {exc}") from None
    summary = d.summary
    summary["model"] = [e.model_dump(mode="json") for e in ctx.params.sensor.effects]
    accepted = sorted(
        (c for c in summary["candidates"] if c["verdict"] == "accepted"),
        key=lambda c: summary["order"].index(c["name"]),
    )  # the diagnosed chain's order
    summary["suggested_effects"] = summary["model"] + [{"name": c["name"], "params": c["params"]} for c in accepted]
    summary["rest"] = rest_check(m, dyn, ctx.read("tactile"), float(ctx.read_json("calibration")["scale"]), ctx.params)
    summary["in_hand_drift"] = drift_check(r, m, ctx.params.replay)
    summary["geometry"] = geometry_check(m, dyn, ctx.read("tools"), r)
    ctx.write_json("diagnose", summary)
    ctx.write_json("diagnose_metrics", metrics(summary))
    floor = summary["heldout_rmse"]["noise_floor"]
    ctx.write_json(
        "diagnose_steps",
        {
            "steps": [
                {
                    "step": s["step"],
                    "heldout_rmse": s["heldout_rmse"],
                    "noise_floor": floor,
                    "added": s["added"] or "model",
                }
                for s in summary["steps"]
            ]
        },
    )
    write_plots(ctx.output_dir("diagnose_plots"), d, p.worst)
