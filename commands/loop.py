"""`scf loop record / show`: the diagnose loop's steps side by side (docs/closing-the-gap.md).

`record STEP` keeps, in loop.json at the project root, what the current artifacts say at this step: the
diagnosis (held-out marker RMSE, floor, accepted effects, remedies), the model's sensor effects and the
remedies on, and the per-frame contact counts of sim-only and aligned on the evaluation splits. `show`
prints the steps with episode-bootstrap intervals and the share of sim-only's gap to aligned (at the first
step) each step recovers; the report stage draws the same as its before/after panel.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from pipeline.cli import out, user_errors
from pipeline.errors import UserError
from report.loop import LOOP as LOOP_FILE, SPLITS, VARIANTS, load_loop as _load_loop, markdown, step_table

loop_app = typer.Typer(help="The diagnose loop's steps: marker RMSE and contact F1, before and after.")

LOOP = Path(LOOP_FILE)


def dump_loop(doc: dict[str, Any]) -> str:
    """One line per step: a loop file stays small and its diffs say which step changed."""
    steps = ",\n".join(json.dumps(s, sort_keys=True, separators=(",", ":")) for s in doc["steps"])
    return '{"steps": [\n' + steps + "\n]}\n" if doc["steps"] else '{"steps": []}\n'


def load_loop(path: Path) -> dict[str, Any]:
    try:
        return _load_loop(path)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def current_step(name: str, note: str, root: Path) -> dict[str, Any]:
    """The step `name` from the artifacts and params.yaml under `root`."""
    import numpy as np
    import zarr

    from pipeline.params import load_params

    diag_path, frames_path = root / "artifacts/diagnose/diagnose.json", root / "artifacts/eval/frames.zarr"
    for p in (diag_path, frames_path):
        if not p.exists():
            raise UserError(f"{p}: missing; run the pipeline (`scf run`) before recording a step")
    d = json.loads(diag_path.read_text())
    g = zarr.open_group(str(frames_path), mode="r")
    if "counts" not in g:
        raise UserError(f"{frames_path}: written before per-frame counts were kept; rerun `scf run stage evaluate`")
    split_names, variant_names = list(g.attrs["split_names"]), list(g.attrs["variant_names"])
    split, variant, frame, episode, counts = (g[k][:] for k in ("split", "variant", "frame", "episode", "counts"))
    frames: dict[str, dict[str, Any]] = {}
    for s in SPLITS:
        for v in VARIANTS:
            if s in split_names and v in variant_names and s != "sim":  # the loop's claim is on the real splits
                rows = (split == split_names.index(s)) & (variant == variant_names.index(v))
                if rows.any():
                    frames.setdefault(s, {})[v] = {"frame": frame[rows].tolist(), "episode": episode[rows].tolist(),
                                                   "counts": np.asarray(counts[rows]).astype(int).tolist()}
    params = load_params(root / "params.yaml")
    return {
        "name": name, "note": note,
        "diagnose": {"heldout_rmse": d["heldout_rmse"], "accepted": d["accepted"],
                     "remedies": {k: d[k].get("remedy", {}) for k in ("rest", "in_hand_drift", "geometry") if k in d}},
        "model": {"effects": [e.name for e in params.sensor.effects], "in_hand_drift": params.replay.in_hand_drift,
                  "tactile_reference": params.train.tactile_reference,
                  "geometry": params.train.geometry.model_dump(mode="json")},
        "frames": frames,
    }


@loop_app.command("record")
@user_errors
def loop_record_cmd(
    step: Annotated[str, typer.Argument(help="the step's name, e.g. 0-baseline, 1-effects")],
    note: Annotated[str, typer.Option(help="what changed at this step")] = "",
    loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
) -> None:
    """Record the current artifacts as a step of the loop (a step of the same name is replaced)."""
    from pipeline.files import write_atomic

    doc = load_loop(loop)
    new = current_step(step, note, Path.cwd())
    doc["steps"] = [s for s in doc["steps"] if s["name"] != step] + [new]
    write_atomic(loop, dump_loop(doc))
    out.print(f"[green]recorded[/] step {step} in {loop} ({len(doc['steps'])} steps); `scf loop show` compares them")


@loop_app.command("show")
@user_errors
def loop_show_cmd(loop: Annotated[Path, typer.Option("--loop", help="the loop file")] = LOOP,
                  as_markdown: Annotated[bool, typer.Option("--markdown", help="print a markdown table")] = False) -> None:
    """The steps: marker RMSE, sim-only and aligned contact F1 with intervals, sim-only's recovery of its gap."""
    steps = load_loop(loop)["steps"]
    if not steps:
        raise UserError(f"{loop}: no steps yet; `scf loop record NAME` after a run")
    lines = markdown(step_table(steps))
    if as_markdown:
        print("\n".join(lines))
        return
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    table = Table(show_header=True)
    for col in cells[0]:
        table.add_column(col, overflow="fold")
    for row in cells[2:]:
        table.add_row(*row)
    out.print(table)
