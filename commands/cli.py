"""`scf`, the whole command line: the engine's app with the domain's command groups added.

The engine (pipeline/cli.py) defines run, stages, status, show, dvc and params defaults and imports no
domain code; this module, above stages/, composes the rest onto it. Importing a group is cheap: each
command imports its domain modules (pybullet, torch, open3d through them) only when it runs.
"""

from __future__ import annotations

from commands import loop_run as _loop_run  # noqa: F401 - registers `scf loop run` on the loop group
from commands import params as _params  # noqa: F401 - registers `scf params check` on the engine's params group
from commands.diagnose import diagnose_app
from commands.effects import effects_app
from commands.loop import loop_app
from commands.predict import predict_cmd
from commands.report import report_cmd
from commands.seeds import seeds_app
from commands.world import world_app
from pipeline.cli import app

app.add_typer(effects_app, name="effects")
app.add_typer(world_app, name="world")
app.add_typer(diagnose_app, name="diagnose")
app.add_typer(loop_app, name="loop")
app.add_typer(seeds_app, name="seeds")
app.command("report")(report_cmd)
app.command("predict")(predict_cmd)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
