"""`scf diagnose show`: the diagnosis's verdict on what is left; `scf diagnose history`: the diagnosis across the
workspace, past commits and DVC experiments."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from pipeline.cli import out, user_errors
from pipeline.errors import UserError

diagnose_app = typer.Typer(help="Diagnose results across commits and experiments.")


def _near_miss_table(misses: list[dict]) -> Table:
    table = Table(show_header=True)
    for col in ("near-miss", "params", "held-out RMSE change", "gain", "p", "missed", "try"):
        table.add_column(col, overflow="fold")
    for m in misses:
        params = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in m["params"].items())
        table.add_row(
            m["name"],
            params,
            f"{m['heldout_change'] * 1e6:+.2f} µm ({m['heldout_change_pct']:+.1f} %)",
            f"{m['heldout_gain']:.3g}",
            f"{m['p_value']:.2g} (Holm {m['holm_threshold']:.2g})",
            m["why"],
            m["command"],
        )
    return table


@diagnose_app.command("show")
@user_errors
def diagnose_show_cmd(
    source: Annotated[Path, typer.Option("--from", help="a diagnose.json")] = Path("artifacts/diagnose/diagnose.json"),
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """The held-out RMSE from the model to the accepted effects, what is left against the noise floor's spread,
    and the near-misses with the command that tries each."""
    if not source.is_file():
        raise UserError(f"{source}: no diagnosis here; run `scf run stage diagnose` (or `dvc repro diagnose`) first")
    doc = json.loads(source.read_text())
    if "residual" not in doc:
        raise UserError(f"{source}: written before diagnose gave a residual verdict; rerun `scf run stage diagnose`")
    if as_json:
        out.print_json(json.dumps({k: doc[k] for k in ("heldout_rmse", "accepted", "residual", "near_misses")}))
        return
    h = doc["heldout_rmse"]
    out.print(
        f"held-out RMSE {h['model'] * 1e6:.2f} µm (model) → {h['final'] * 1e6:.2f} µm "
        f"(accepted: {', '.join(doc['accepted']) or 'none'}); ambiguous: "
        + ("; ".join(" or ".join(p) for p in doc["ambiguous"]) or "none")
    )
    out.print(doc["residual"]["text"], markup=False, highlight=False)
    if doc["near_misses"]:
        out.print(_near_miss_table(doc["near_misses"]))


@diagnose_app.command("history")
@user_errors
def diagnose_history_cmd(
    limit: Annotated[int, typer.Option(help="commits to look back")] = 50,
    plot: Annotated[Path, typer.Option(help="where to write the plot (offline HTML)")] = Path(
        "artifacts/diagnose-history.html"
    ),
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """Held-out RMSE, noise floor and accepted effects of the workspace, past commits and DVC experiments."""
    from dataclasses import asdict

    from commands.history import history
    from report.figures import history_figure
    from report.html import standalone_html

    entries = history(Path.cwd(), limit)
    if not entries:
        raise UserError(
            "no diagnosis found in the workspace, the git history or DVC experiments; "
            "run `scf run stage diagnose` (or `dvc repro diagnose`) first"
        )
    if as_json:
        out.print_json(json.dumps([asdict(e) for e in entries]))
        return
    table = Table(show_header=True)
    for col in (
        "where",
        "rev",
        "held-out RMSE (µm)",
        "floor (µm)",
        "ratio",
        "model effects",
        "accepted",
        "unexplained",
    ):
        table.add_column(col, overflow="fold")
    for e in entries:
        table.add_row(
            e.label,
            e.rev,
            f"{e.heldout_rmse * 1e6:.2f}",
            f"{e.noise_floor * 1e6:.2f}",
            f"{e.heldout_rmse / e.noise_floor:.2f}",
            ", ".join(e.model) or "-",
            ", ".join(e.accepted) or "-",
            "yes" if e.unexplained else "no",
        )
    out.print(table)
    plot.parent.mkdir(parents=True, exist_ok=True)
    plot.write_text(standalone_html(history_figure(entries), "diagnose history"))
    out.print(f"plot: {plot}")
