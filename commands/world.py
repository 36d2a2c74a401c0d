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
