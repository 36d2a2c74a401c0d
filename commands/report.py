"""`scf report`: where the offline HTML report is, and --open to show it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import out, user_errors
from pipeline.errors import UserError


def _table(readme: Path | None) -> None:
    import json

    from commands import git_state
    from report.readme import metrics_table, replace_block
    from schemas.variants import VARIANTS

    path = Path("artifacts/eval/metrics.json")
    if not path.is_file():
        raise UserError(f"{path}: no metrics yet; run `scf run` (or `scf run --stage evaluate`)")
    rev = git_state.commit(short=True)
    table = metrics_table(json.loads(path.read_text()), VARIANTS)
    block = f"{table}\n\n(written by `scf report --table` from {path} at commit {rev} on params.yaml)"
    if readme is None:
        out.print(block, markup=False, highlight=False)
        return
    try:
        readme.write_text(replace_block(readme.read_text(), block))
    except ValueError as exc:
        raise UserError(f"--readme {readme}: {exc}") from None
    out.print(f"wrote the table into {readme}")


@user_errors
def report_cmd(
    open_: Annotated[bool, typer.Option("--open", help="open it in the default browser")] = False,
    table: Annotated[
        bool, typer.Option("--table", help="print the README's results table from eval/metrics.json")
    ] = False,
    readme: Annotated[
        Path | None,
        typer.Option("--readme", help="with --table: write it into this file, between its scf report --table markers"),
    ] = None,
) -> None:
    """Where the offline HTML report is (after `scf run`); --open shows it; --table prints the results table."""
    if table:
        _table(readme)
        return
    path = Path("artifacts/report/index.html")
    if not path.is_file():
        raise UserError(f"{path}: no report yet; run `scf run` (or `scf run stage report`)")
    out.print(f"report: {path.resolve()}")
    if open_:
        import webbrowser

        webbrowser.open(path.resolve().as_uri())
