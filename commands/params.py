"""`scf params check`: the params models' validation, then the checks the stages make when they start."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import out, params_app, user_errors
from pipeline.errors import UserError
from schemas.params import Params


@params_app.command("check")
@user_errors
def params_check_cmd(params: Annotated[Path, typer.Argument(help="params file")] = Path("params.yaml")) -> None:
    """Validate a params file as the stages will (exit 2 with every problem named): strict types and bounds,
    then what the stages check when they start — effects resolved against their bounded params, plugins
    importable, the world file valid."""
    from pipeline.params import load_params

    check_semantics(load_params(params), params)
    out.print(f"{params}: valid")


def check_semantics(p: Params, params: Path) -> None:
    """The checks stages make at start-up beyond the params models (the same functions they call)."""
    from stages.sensor_setup import sensor_effects

    sensor_effects(p.sensor, params)
    if p.measure.source == "world":
        from stages.worlds import load_world

        load_world(p.measure.world, Path.cwd())
    elif not Path(p.measure.path).is_dir():
        raise UserError(f"{params}: measure.path: expected a recording directory, found {p.measure.path} (missing)")
