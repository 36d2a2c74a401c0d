"""The domain's commands of `scf` (effects, world, diagnose history, report, params check), above stages/.

`commands.cli:app` is the `scf` entry point: the engine's app (pipeline/cli.py, which knows no domain)
with these groups added by `app.add_typer`.
"""

from pipeline.cpu import pin as _pin_cpu_path

_pin_cpu_path()  # before any command imports numpy or torch: every stage process starts here (pipeline/cpu.py)
