"""`scf diagnose history`: the diagnosis across the workspace, past commits and DVC experiments."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from pipeline.cli import out, user_errors
from pipeline.errors import UserError

diagnose_app = typer.Typer(help="Diagnose results across commits and experiments.")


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
