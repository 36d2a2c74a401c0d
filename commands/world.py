"""`scf world export`: a synthetic world written as a recording in the import format."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import out, user_errors
from pipeline.errors import UserError

world_app = typer.Typer(help="Synthetic worlds: the stand-in for a real rig.")


@world_app.command("export")
@user_errors
def world_export_cmd(
    out_dir: Annotated[Path, typer.Option("--out", help="recording directory to write")],
    world: Annotated[str | None, typer.Option("--world", help="world name (worlds/NAME.yaml)")] = None,
    config: Annotated[Path | None, typer.Option("--config", help="world YAML file")] = None,
    params: Annotated[Path, typer.Option("--params", "-p", help="params file (labeler settings)")] = Path(
        "params.yaml"
    ),
) -> None:
    """Write a world's recording in the import format (measured.zarr + calibration.zarr, no oracle)."""
    from pipeline.params import load_params
    from schemas.params import Params
    from stages.recording import export_recording
    from stages.worlds import load_world, measure_world

    if (world is None) == (config is None):
        raise UserError("world export: expected exactly one of --world NAME or --config FILE")
    p = load_params(params) if params.is_file() else Params()
    cfg = load_world(world if world is not None else str(config), Path.cwd())
    for path in export_recording(measure_world(cfg, p.label_prob, p.label_force), out_dir):
        out.print(f"[green]wrote[/] {path}")


@world_app.command("labels")
@user_errors
def world_labels_cmd(
    real: Annotated[Path, typer.Option("--real", help="the measure and label-real outputs")] = Path("artifacts/real"),
) -> None:
    """The pseudo-labels of a synthetic world's recording against its oracle, per tool category: F1 and force nMSE
    on every frame and on the frames label-real marked valid, and the contact gate's frame-level precision and
    recall (after `scf run stage label-real`)."""
    from rich.table import Table

    from learning.label_quality import label_quality
    from pipeline.store import open_artifact
    from schemas.measurement import MEASURED
    from schemas.oracle import ORACLE
    from schemas.real import REAL_LABELS

    try:
        m, labels, oracle = (
            open_artifact(real / name, spec)
            for name, spec in (("measured.zarr", MEASURED), ("labels.zarr", REAL_LABELS), ("oracle.zarr", ORACLE))
        )
    except FileNotFoundError as exc:
        raise UserError(f"--real: expected measured, labels and oracle under {real}, found {exc}") from None
    if not oracle.attrs.get("available"):
        raise UserError(f"{real / 'oracle.zarr'}: expected a world's oracle, found none (an imported recording)")
    rows = label_quality(
        labels.numpy("prob"),
        labels.numpy("force"),
        labels.numpy("valid") == 1,
        oracle.numpy("prob"),
        oracle.numpy("force"),
        m.numpy("tool_category")[m.numpy("tool")],
        m.attrs["category_names"],
        labels.numpy("in_contact") == 1,
    )
    gate = labels.attrs.get("gate", "markers")
    table = Table(
        "category",
        "frames",
        "valid",
        "F1 all",
        "F1 valid",
        "nMSE all",
        "nMSE valid",
        "gate P",
        "gate R",
        title=f"pseudo-labels against the oracle (contact gate: {gate})",
        padding=(0, 1),
        pad_edge=False,
    )
    for column in table.columns:
        column.no_wrap = True
    keys = ("f1_all", "f1_valid", "force_nmse_all", "force_nmse_valid", "gate_precision", "gate_recall")
    for r in rows:
        table.add_row(r["category"], str(r["frames"]), str(r["valid"]), *(f"{r[k]:.3f}" for k in keys))
    out.print(table)
