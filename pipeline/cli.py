"""The engine's commands of `scf`: run stages, inspect the DAG and artifacts, keep dvc.yaml in sync with the registry.

They know no domain: the domain's commands (effects, world, diagnose history, report, params check) are in
commands/, whose `commands.cli:app` adds them to this `app` and is the `scf` entry point.
"""

from __future__ import annotations

import functools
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
run_app = typer.Typer(
    help="Run the pipeline: the stale stages of the DAG (as `dvc repro`, side by side), or one stage now."
)
dvc_app = typer.Typer(help="DVC wiring derived from the stage registry.")
app.add_typer(run_app, name="run")
app.add_typer(dvc_app, name="dvc")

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

    return wrapper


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


def _use_params(path: Path) -> None:
    """DVC tracks params.yaml, so another config becomes the workspace's params.yaml (validated first: a bad
    file exits 2 and leaves params.yaml as it was), the way `dvc exp run` sees a changed workspace."""
    from pipeline.files import write_atomic
    from pipeline.params import load_params, params_yaml, read_yaml

    if not path.is_file():
        raise UserError(f"--params: expected a params file, found no file at {path}")
    full = load_params(path).model_dump(mode="json")
    missing = {k: v for k, v in full.items() if k not in read_yaml(path)}
    text = path.read_text()
    if missing:  # every stage's section must be in params.yaml for DVC: the file's own, then the defaults
        text = text.rstrip("\n") + f"\n# sections {path} leaves out, at their defaults\n" + params_yaml(missing)
    target = Path("params.yaml")
    data = text.encode()
    if path.resolve() != target.resolve() and (not target.is_file() or target.read_bytes() != data):
        write_atomic(target, data)
        out.print(f"params.yaml set from {path} (`git checkout params.yaml` restores the default)")


@run_app.callback(invoke_without_command=True)
@user_errors
def run_all(
    ctx: typer.Context,
    force: Annotated[bool, typer.Option("--force", "-f", help="rerun every stage even if cached")] = False,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            help=(
                "stages run side by side, each recorded in dvc.lock when it ends (default: the usable cores; "
                "1: plain `dvc repro`)"
            ),
        ),
    ] = None,
    stages: Annotated[
        list[str] | None, typer.Option("--stage", "-s", help=("only this stage and what it needs (repeatable)"))
    ] = None,
    params: Annotated[
        Path | None,
        typer.Option(
            "--params",
            "-p",
            help=(
                "make this file the workspace's params.yaml first (e.g. params/bench.yaml); "
                "`git checkout params.yaml` restores the default"
            ),
        ),
    ] = None,
) -> None:
    """Without a subcommand: reproduce the DAG (only stale stages rerun), as `dvc repro` does."""
    from pipeline import scheduler

    if ctx.invoked_subcommand is not None:
        return
    if not Path("dvc.yaml").is_file():
        raise UserError("dvc.yaml not found: run from the repository root (or `scf dvc sync` to create it)")
    jobs = scheduler.usable_cores() if jobs is None else jobs
    if jobs < 1:
        raise UserError(f"--jobs: expected a number of stages >= 1, found {jobs}")
    targets = list(stages or [])
    scheduler.check_targets(targets)
    if params is not None:
        _use_params(params)
    code = reproduce(targets, force, jobs)
    if code != 0:
        raise typer.Exit(code)
    _print_artifacts()


def reproduce(targets: list[str], force: bool, jobs: int) -> int:
    """The stale stages of the DAG (those `targets` need; all with `force`), `jobs` side by side, each recorded
    in dvc.lock when it ends; returns the exit code (`scf run`'s body, which `scf loop run` calls too)."""
    from pipeline import scheduler

    if jobs == 1:
        return subprocess.call([_tool("dvc"), "repro", *(["--force"] if force else []), *targets], env=_env())
    todo, graph, order = scheduler.plan(targets, force, _tool("dvc"), _env())
    if not todo:
        out.print("Data and pipelines are up to date.")
    with out.status("starting", spinner="dots") as status:
        return scheduler.run_parallel(
            todo,
            graph,
            order,
            jobs,
            scheduler.scf_stage_runner(_env()),
            _tool("dvc"),
            _env(),
            lambda text: out.print(text, markup=False, highlight=False, soft_wrap=True),
            show=(lambda line: status.update(f"running: {line}")) if out.is_terminal else None,
        )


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
                    items = (
                        ", ".join(f"{k} ({v})" for k, v in detail.items()) if isinstance(detail, dict) else str(detail)
                    )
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
        group = (
            open_artifact(path, ref.spec).group
            if ref is not None and ref.spec is not None
            else zarr.open_group(str(path), mode="r")
        )
        arrays = list(iter_arrays(group))
        attrs = dict(group.attrs)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - zarr raises many types for bad metadata
        raise UserError(
            f"{path}: expected readable zarr v3 metadata, found {type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:200]}"
        ) from None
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
