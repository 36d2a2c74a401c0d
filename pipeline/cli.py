"""`scf`: run stages, inspect the DAG and artifacts, keep dvc.yaml in sync with the registry."""

from __future__ import annotations

import functools
import inspect
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.table import Table

from pipeline.errors import UserError
from pipeline.registry import STAGES, artifact, artifact_for_path, stage_names

app = typer.Typer(help="SCF: Semantic-Contact Fields pipeline", no_args_is_help=True, add_completion=False)
run_app = typer.Typer(help="Run the pipeline: the whole DAG through `dvc repro`, or one stage now.")
dvc_app = typer.Typer(help="DVC wiring derived from the stage registry.")
app.add_typer(run_app, name="run")
app.add_typer(dvc_app, name="dvc")
effects_app = typer.Typer(help="The sensor-effect library: what each effect models and its bounded params.")
app.add_typer(effects_app, name="effects")
diagnose_app = typer.Typer(help="Diagnose results across commits and experiments.")
app.add_typer(diagnose_app, name="diagnose")

out = Console()
err = Console(stderr=True)
F = TypeVar("F", bound=Callable[..., Any])


def user_errors(fn: F) -> F:
    """Bad input → its one message on stderr and exit code 2, no traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except UserError as exc:
            err.print(f"[bold red]error:[/] {exc}", markup=True, highlight=False, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None

    return wrapper  # type: ignore[return-value]


def _tool(name: str) -> str:
    """An executable of this environment (dvc, scf), falling back to PATH."""
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else (shutil.which(name) or name)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("DVC_NO_ANALYTICS", "1")
    return env


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def _size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _print_artifacts() -> None:
    """Every output of every stage (each variant's too) that exists, with its size."""
    from pipeline.registry import get_stage

    table = Table(title="artifacts", show_header=True)
    for col in ("stage", "path", "size"):
        table.add_column(col)
    for name in stage_names():
        stage = get_stage(name)
        for key in stage.outputs:
            path = Path(stage.path(key))
            if path.exists():
                table.add_row(name, str(path), _human(_size(path)))
    out.print(table)


@run_app.callback(invoke_without_command=True)
@user_errors
def run_all(
    ctx: typer.Context,
    force: Annotated[bool, typer.Option("--force", "-f", help="rerun every stage even if cached")] = False,
) -> None:
    """Without a subcommand: reproduce the whole DAG with `dvc repro` (only stale stages rerun)."""
    if ctx.invoked_subcommand is not None:
        return
    if not Path("dvc.yaml").is_file():
        raise UserError("dvc.yaml not found: run from the repository root (or `scf dvc sync` to create it)")
    cmd = [_tool("dvc"), "repro"] + (["--force"] if force else [])
    code = subprocess.call(cmd, env=_env())
    if code != 0:
        raise typer.Exit(code)
    _print_artifacts()


@run_app.command("stage")
@user_errors
def run_stage_cmd(
    name: Annotated[str, typer.Argument(help="stage name, e.g. tools, label-real")],
    params: Annotated[Path, typer.Option("--params", "-p", help="params file")] = Path("params.yaml"),
    device: Annotated[str | None, typer.Option("--device", help="training device: cpu or cuda (train@* only)")] = None,
) -> None:
    """Run one stage now, regardless of the cache (`dvc repro` calls this)."""
    from pipeline.context import run_stage

    if device not in (None, "cpu", "cuda"):
        raise UserError(f"--device: expected cpu or cuda, found {device!r}")
    paths = run_stage(name, params, options={"device": device} if device else None)
    for p in paths:
        out.print(f"[green]wrote[/] {os.path.relpath(p)}")


@app.command("stages")
def stages_cmd() -> None:
    """The DAG as a table: stage, inputs, outputs, params section."""
    table = Table(show_header=True)
    for col in ("stage", "inputs", "outputs", "params", "what"):
        table.add_column(col)
    for s in STAGES:
        table.add_row(
            s.name,
            "\n".join(artifact(k).path for k in s.inputs) or "-",
            "\n".join(artifact(k).path for k in s.outputs),
            ", ".join(("seed", *s.sections)),
            s.description,
        )
    out.print(table)


@app.command("status")
@user_errors
def status_cmd() -> None:
    """Which stages are stale (asks `dvc status`)."""
    if not Path("dvc.yaml").is_file():
        raise UserError("dvc.yaml not found: run from the repository root")
    res = subprocess.run([_tool("dvc"), "status", "--json"], capture_output=True, text=True, env=_env())
    if res.returncode != 0:
        raise UserError(f"dvc status failed: {res.stderr.strip()}")
    report: dict[str, Any] = json.loads(res.stdout or "{}")
    table = Table(show_header=True)
    table.add_column("stage")
    table.add_column("state")
    for name in stage_names():
        changes = report.get(name)
        if not changes:
            table.add_row(name, "[green]up to date[/]")
            continue
        what = []
        for change in changes:
            if isinstance(change, dict):
                for kind, detail in change.items():
                    items = ", ".join(f"{k} ({v})" for k, v in detail.items()) if isinstance(detail, dict) else str(detail)
                    what.append(f"{kind}: {items}")
            else:
                what.append(str(change))
        table.add_row(name, "[yellow]stale[/] " + "; ".join(what))
    out.print(table)


@app.command("show")
@user_errors
def show_cmd(path: Annotated[Path, typer.Argument(help="an artifact, e.g. artifacts/tools.zarr")]) -> None:
    """An artifact's arrays (shape, dtype, dims, units, chunks, shards) and its provenance."""
    import zarr

    from pipeline.store import PROVENANCE_KEY, iter_arrays, open_artifact

    if not (path / "zarr.json").is_file():
        raise UserError(f"{path}: not a zarr v3 artifact (no zarr.json)")
    ref = artifact_for_path(str(path))
    try:  # malformed metadata (a bad zarr.json, an unknown codec) is an error line, not zarr's traceback
        group = open_artifact(path, ref.spec).group if ref is not None and ref.spec is not None else zarr.open_group(str(path), mode="r")
        arrays = list(iter_arrays(group))
        attrs = dict(group.attrs)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - zarr raises many types for bad metadata
        raise UserError(f"{path}: expected readable zarr v3 metadata, found {type(exc).__name__}: "
                        f"{' '.join(str(exc).split())[:200]}") from None
    table = Table(title=str(path), show_header=True)
    for col in ("array", "shape", "dtype", "dims", "units", "chunks", "shards"):
        table.add_column(col, overflow="fold")
    for name, arr in arrays:
        table.add_row(
            name,
            str(tuple(arr.shape)),
            str(arr.dtype),
            ", ".join(arr.metadata.dimension_names or ()),
            str(arr.attrs.get("units", "")),
            str(tuple(arr.chunks)),
            str(tuple(arr.shards)) if arr.shards else "-",
        )
    out.print(table)
    prov = attrs.pop(PROVENANCE_KEY, None)
    for k, v in sorted(attrs.items()):
        out.print(f"[bold]{k}[/]: {json.dumps(v)}", soft_wrap=True)
    if prov is not None:
        out.print("[bold]provenance[/]:")
        out.print_json(json.dumps(prov))


@dvc_app.command("sync")
@user_errors
def dvc_sync_cmd(
    check: Annotated[bool, typer.Option("--check", help="exit 1 and show the diff when dvc.yaml is stale")] = False,
    path: Annotated[Path, typer.Option("--file", help="dvc.yaml to write or check")] = Path("dvc.yaml"),
) -> None:
    """Write dvc.yaml from the stage registry (or check that it is current)."""
    from pipeline.dvcsync import diff, render

    delta = diff(path)
    if check:
        if delta:
            out.print(delta, markup=False, highlight=False)
            err.print(f"{path} has drifted from the stage registry: run `scf dvc sync`")
            raise typer.Exit(1)
        out.print(f"{path} is in sync with the registry ({len(STAGES)} stages)")
        return
    path.write_text(render())
    out.print(f"wrote {path} ({len(STAGES)} stages)" + ("" if delta else ", unchanged"))


params_app = typer.Typer(help="params.yaml: defaults and validation.")
app.add_typer(params_app, name="params")


@params_app.command("defaults")
def params_defaults_cmd() -> None:
    """Print a params.yaml with every section at its defaults."""
    from pipeline.params import PARAMS_HEADER, defaults_yaml

    sys.stdout.write(defaults_yaml(PARAMS_HEADER))


@params_app.command("check")
@user_errors
def params_check_cmd(params: Annotated[Path, typer.Argument(help="params file")] = Path("params.yaml")) -> None:
    """Validate a params file as the stages will (exit 2 with every problem named): strict types and bounds,
    then what the stages check when they start — effects resolved against their bounded params, plugins
    importable, the world file valid."""
    from pipeline.params import load_params

    check_semantics(load_params(params), params)
    out.print(f"{params}: valid")


def check_semantics(p: Any, params: Path) -> None:
    """The checks stages make at start-up beyond the params models (the same functions they call)."""
    from physics.effects import EffectError, load_plugins, resolve

    try:
        registry = load_plugins(p.sensor.plugins)
        resolve([e.model_dump() for e in p.sensor.effects], registry)
    except EffectError as exc:
        raise UserError(f"{params}: {exc}") from None
    if p.measure.source == "world":
        from stages.measure import load_world

        load_world(p.measure.world, Path.cwd())
    elif not Path(p.measure.path).is_dir():
        raise UserError(f"{params}: measure.path: expected a recording directory, found {p.measure.path} (missing)")


world_app = typer.Typer(help="Synthetic worlds: the stand-in for a real rig.")
app.add_typer(world_app, name="world")


@world_app.command("export")
@user_errors
def world_export_cmd(
    out_dir: Annotated[Path, typer.Option("--out", help="recording directory to write")],
    world: Annotated[str | None, typer.Option("--world", help="world name (worlds/NAME.yaml)")] = None,
    config: Annotated[Path | None, typer.Option("--config", help="world YAML file")] = None,
    params: Annotated[Path, typer.Option("--params", "-p", help="params file (labeler settings)")] = Path("params.yaml"),
) -> None:
    """Write a world's recording in the import format (measured.zarr + calibration.zarr, no oracle)."""
    from pipeline.params import load_params
    from schemas.params import Params
    from stages.measure import build_world, export_recording, load_world

    if (world is None) == (config is None):
        raise UserError("world export: expected exactly one of --world NAME or --config FILE")
    p = load_params(params) if params.is_file() else Params()
    cfg = load_world(world if world is not None else str(config), Path.cwd())
    for path in export_recording(build_world(cfg, p.label_prob.model_dump(), p.label_force.model_dump()), out_dir):
        out.print(f"[green]wrote[/] {path}")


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
        "artifacts/diagnose/diagnose.json"),
    params: Annotated[Path, typer.Option("--params", "-p", help="params file to edit")] = Path("params.yaml"),
) -> None:
    """Switch an effect on in params.yaml with the params diagnose fitted (comments and order kept)."""
    from pipeline.effects_edit import add_effect, candidate_from

    cand = candidate_from(source, name)
    if cand.get("verdict") != "accepted":
        err.print(f"note: diagnose did not accept {name} (verdict: {cand.get('verdict')}); adding it as asked")
    what = add_effect(params, name, cand["params"], _effect_registry(params))
    shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in cand["params"].items())
    out.print(f"[green]{what}[/] {name} ({shown}) in {params}:sensor.effects; `dvc repro` reruns tactile, replay, "
              "training and what follows")


@effects_app.command("remove")
@user_errors
def effects_remove_cmd(
    name: Annotated[str, typer.Argument(help="effect to switch off")],
    params: Annotated[Path, typer.Option("--params", "-p", help="params file to edit")] = Path("params.yaml"),
) -> None:
    """Switch an effect off (remove it from sensor.effects in params.yaml)."""
    from pipeline.effects_edit import remove_effect

    remove_effect(params, name)
    out.print(f"[green]removed[/] {name} from {params}:sensor.effects")


@diagnose_app.command("history")
@user_errors
def diagnose_history_cmd(
    limit: Annotated[int, typer.Option(help="commits to look back")] = 50,
    plot: Annotated[Path, typer.Option(help="where to write the plot (offline HTML)")] = Path(
        "artifacts/diagnose-history.html"),
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """Held-out RMSE, noise floor and accepted effects of the workspace, past commits and DVC experiments."""
    from dataclasses import asdict

    from learning.report import standalone_html
    from pipeline.history import history, history_figure

    entries = history(Path.cwd(), limit)
    if not entries:
        raise UserError("no diagnosis found in the workspace, the git history or DVC experiments; "
                        "run `scf run stage diagnose` (or `dvc repro diagnose`) first")
    if as_json:
        out.print_json(json.dumps([asdict(e) for e in entries]))
        return
    table = Table(show_header=True)
    for col in ("where", "rev", "held-out RMSE (µm)", "floor (µm)", "ratio", "model effects", "accepted", "unexplained"):
        table.add_column(col, overflow="fold")
    for e in entries:
        table.add_row(e.label, e.rev, f"{e.heldout_rmse * 1e6:.2f}", f"{e.noise_floor * 1e6:.2f}",
                      f"{e.heldout_rmse / e.noise_floor:.2f}", ", ".join(e.model) or "-", ", ".join(e.accepted) or "-",
                      "yes" if e.unexplained else "no")
    out.print(table)
    plot.parent.mkdir(parents=True, exist_ok=True)
    plot.write_text(standalone_html(history_figure(entries), "diagnose history"))
    out.print(f"plot: {plot}")


@app.command("report")
@user_errors
def report_cmd(
    open_: Annotated[bool, typer.Option("--open", help="open it in the default browser")] = False,
) -> None:
    """Where the offline HTML report is (after `scf run`); --open shows it."""
    path = Path("artifacts/report/index.html")
    if not path.is_file():
        raise UserError(f"{path}: no report yet; run `scf run` (or `scf run stage report`)")
    out.print(f"report: {path.resolve()}")
    if open_:
        import webbrowser

        webbrowser.open(path.resolve().as_uri())


def main() -> None:
    app()


if __name__ == "__main__":
    main()
