"""`scf report`: where the offline HTML report is, and --open to show it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import out, user_errors
from pipeline.errors import UserError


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
