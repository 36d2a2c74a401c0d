"""`scf effects`: the sensor-effect library listed and shown, and effects switched on or off in params.yaml."""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from pipeline.cli import err, out, user_errors
from pipeline.errors import UserError

effects_app = typer.Typer(help="The sensor-effect library: what each effect models and its bounded params.")


def _effect_registry(params: Path) -> dict[str, Any]:
    """Built-in effects plus the plugins named in the params file's `sensor.plugins` (if it exists)."""
    from physics.effects import BUILTIN, EffectError, load_plugins
    from pipeline.params import load_params

    plugins: tuple[str, ...] = ()
    if params.is_file():
        plugins = load_params(params).sensor.plugins
    try:
        return load_plugins(plugins) if plugins else dict(BUILTIN)
    except EffectError as exc:
        raise UserError(f"{params}: {exc}") from None


def _effect_table(rows: list[dict[str, Any]]) -> Table:
    table = Table(show_header=True)
    for col in ("effect", "level", "params: default \\[lower, upper] unit", "residual follows"):
        table.add_column(col, overflow="fold")
    for r in rows:
        ps = "\n".join(f"{p['name']} = {p['default']} [{p['lower']}, {p['upper']}] {p['unit']}" for p in r["params"])
        table.add_row(r["name"], r["level"], ps, r["signature"])
    return table


@effects_app.command("list")
@user_errors
def effects_list_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
    params: Annotated[Path, typer.Option("--params", "-p", help="params file naming plugins")] = Path("params.yaml"),
) -> None:
    """Every effect: name, level, params with bounds and defaults, signature."""
    from physics.effects import describe

    rows = describe(_effect_registry(params))
    if as_json:
        out.print_json(json.dumps(rows))
    else:
        out.print(_effect_table(rows))


@effects_app.command("show")
@user_errors
def effects_show_cmd(
    name: Annotated[str, typer.Argument(help="effect name, e.g. viscoelastic")],
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
    params: Annotated[Path, typer.Option("--params", "-p", help="params file naming plugins")] = Path("params.yaml"),
) -> None:
    """One effect in full: its model, params and the covariates its residual follows."""
    from physics.effects import describe

    registry = _effect_registry(params)
    if name not in registry:
        raise UserError(f"unknown effect {name!r}; known effects: {', '.join(registry)}")
    row = next(r for r in describe(registry) if r["name"] == name)
    if as_json:
        out.print_json(json.dumps(row))
        return
    out.print(f"[bold]{name}[/] ({row['level']} level)")
    out.print(inspect.cleandoc(registry[name].__doc__ or row["summary"]), markup=False, highlight=False)
    out.print(f"residual follows: {row['signature']}  (covariates: {', '.join(row['covariates']) or '-'})")
    out.print(_effect_table([row]))


@effects_app.command("add")
@user_errors
def effects_add_cmd(
    name: Annotated[str, typer.Argument(help="effect to switch on, e.g. viscoelastic")],
    source: Annotated[Path, typer.Option("--from", help="a diagnose.json holding the fitted params")] = Path(
        "artifacts/diagnose/diagnose.json"
    ),
    params: Annotated[Path, typer.Option("--params", "-p", help="params file to edit")] = Path("params.yaml"),
) -> None:
    """Switch an effect on in params.yaml with the params diagnose fitted (comments and order kept)."""
    what, fitted = add_from_diagnosis(name, source, params)
    shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in fitted.items())
    out.print(
        f"[green]{what}[/] {name} ({shown}) in {params}:sensor.effects; `dvc repro` reruns tactile, replay, "
        "training and what follows"
    )


def add_from_diagnosis(name: str, source: Path, params: Path) -> tuple[str, dict[str, Any]]:
    """`name` switched on in `params` with the params `source` (a diagnose.json) fitted, notes on stderr;
    ('added' or 'updated', the params written)."""
    from commands.effects_edit import add_effect, calibrated_params, candidate_from, near_miss_from, order_from

    cand = candidate_from(source, name)
    miss = near_miss_from(source, name)
    if miss is not None:
        err.print(
            f"note: {name} is a near-miss of the diagnosis (held-out RMSE {miss['heldout_change_pct']:+.1f} %; "
            f"{miss['why']}); adding it to try"
        )
    elif cand.get("verdict") != "accepted":
        err.print(f"note: diagnose did not accept {name} (verdict: {cand.get('verdict')}); adding it as asked")
    fitted = calibrated_params(name, cand["params"])
    if fitted != cand["params"]:
        err.print(
            "note: the gain is normalized to a unit response on the calibrated axis (s_y cos θ = 1): the "
            "calibration stage already sets the overall scale"
        )
    return add_effect(params, name, fitted, _effect_registry(params), order_from(source)), fitted


@effects_app.command("remedies")
@user_errors
def effects_remedies_cmd(
    source: Annotated[Path, typer.Option("--from", help="a diagnose.json")] = Path("artifacts/diagnose/diagnose.json"),
    apply: Annotated[bool, typer.Option("--apply", help="write the remedies to the params file")] = False,
    params: Annotated[Path, typer.Option("--params", "-p", help="params file to edit")] = Path("params.yaml"),
) -> None:
    """What diagnose found that no sensor effect models (the rest field, the recorded pose's drift) and the
    training params that make the model robust to it; --apply writes them."""
    from commands.effects_edit import remedies_from, set_params

    found = remedies_from(source)
    if not found:
        out.print(
            "no remedies: the rest fields and the recorded geometry are inside the simulator's range, and no "
            "in-hand drift was fitted"
        )
        return
    for check, values in found.items():
        out.print(f"{check}: " + ", ".join(f"{k}={v}" for k, v in values.items()))
    if apply:
        set_params(params, {k: v for values in found.values() for k, v in values.items()})
        out.print(f"[green]applied[/] in {params}; `dvc repro` retrains the models and reruns what follows")


@effects_app.command("remove")
@user_errors
def effects_remove_cmd(
    name: Annotated[str, typer.Argument(help="effect to switch off")],
    params: Annotated[Path, typer.Option("--params", "-p", help="params file to edit")] = Path("params.yaml"),
) -> None:
    """Switch an effect off (remove it from sensor.effects in params.yaml)."""
    from commands.effects_edit import remove_effect

    remove_effect(params, name)
    out.print(f"[green]removed[/] {name} from {params}:sensor.effects")
