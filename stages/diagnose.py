"""Stage `diagnose`: measured vs replayed markers — where the model fails and which effect is missing (docs/design.md 8)."""

from __future__ import annotations

from typing import Any

import numpy as np

from physics.diagnose import DiagnoseConfig, Diagnosis, Episode, run as diagnose_run
from physics.pads import PadModel
from physics.sensor import LOAD_FIELDS, SensorState
from pipeline.context import StageContext
from pipeline.errors import UserError
from pipeline.runtime import map_items
from report.diagnose_figures import grid_figure, quiver_figure, steps_figure, where_figure
from report.html import standalone_html
from schemas.base import config_from
from stages.sensor_setup import replay_filters, sensor_effects


def episodes(ctx: StageContext) -> list[Episode]:
    """Every measured episode beside the model's sensor state for it (replay.zarr)."""
    m, r = ctx.read("measured"), ctx.read("replay")
    if r.numpy("phase").shape[0] != m.numpy("t").shape[0]:
        raise UserError("artifacts/real/replay.zarr does not match artifacts/real/measured.zarr (frame counts differ); "
                        "rerun `scf run stage replay`")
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
        state = SensorState.of_episode(t[frames] - t[frames][0], t[frames], {k: a[frames] for k, a in arrays.items()},
                                       PadModel(**dict(zip(fields, r.attrs["pads"][e], strict=True))), ctx.rng(e))
        out.append(Episode(state, markers[frames], category=str(cats[int(tool_cat[ep_tool[e]])]), name=f"episode {e}"))
    return out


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
    }
    out.update({f"gain.{c['name']}": c["heldout_gain"] for c in summary["candidates"]})
    return out


def write_plots(ctx: StageContext, d: Diagnosis, worst: int) -> None:
    s = d.summary
    floor = s["heldout_rmse"]["noise_floor"]
    figures = {"where": where_figure(s["where"], floor), "grid": grid_figure(s["grid"]),
               "steps": steps_figure(s["steps"], floor)}
    for i in s["worst_episodes"][:worst]:
        err = np.mean((d.measured[i] - d.replayed[i]) ** 2, axis=(1, 2, 3))
        k = int(np.argmax(err))
        name = s["episodes"][i]["name"]
        figures[f"quiver-{i}"] = quiver_figure(d.measured[i][k], d.replayed[i][k],
                                               f"{name} ({s['episodes'][i]['category']}), frame {k}: worst residual")
    out = ctx.output_dir("diagnose_plots")
    for name, fig in figures.items():
        (out / f"{name}.html").write_text(standalone_html(fig, name))
        (out / f"{name}.json").write_text(fig.to_json())


def run(ctx: StageContext) -> None:
    p = ctx.params.diagnose
    registry, current = sensor_effects(ctx)
    cfg = config_from(DiagnoseConfig, p, seed=ctx.seed)
    try:
        d = diagnose_run(episodes(ctx), current, registry, replay_filters(ctx), cfg, mapper=map_items)
    except ValueError as exc:
        raise UserError(f"diagnose: {exc}") from None
    summary = d.summary
    summary["model"] = [e.model_dump(mode="json") for e in ctx.params.sensor.effects]
    summary["suggested_effects"] = summary["model"] + [
        {"name": c["name"], "params": c["params"]} for c in summary["candidates"] if c["verdict"] == "accepted"]
    ctx.write_json("diagnose", summary)
    ctx.write_json("diagnose_metrics", metrics(summary))
    floor = summary["heldout_rmse"]["noise_floor"]
    ctx.write_json("diagnose_steps", {"steps": [{"step": s["step"], "heldout_rmse": s["heldout_rmse"],
                                                 "noise_floor": floor, "added": s["added"] or "model"}
                                                for s in summary["steps"]]})
    write_plots(ctx, d, p.worst)
