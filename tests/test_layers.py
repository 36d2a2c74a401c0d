"""Commands import no stage: a command uses the stages' shared library (stages/common.py, stages/worlds.py,
stages/recording.py, ...), never a module the stage registry names as a stage's, so a stage stays free to change
what its module holds."""

from __future__ import annotations

import ast
from pathlib import Path

from pipeline.registry import STAGES

REPO = Path(__file__).resolve().parent.parent


def imported_modules(source: str) -> set[str]:
    """Every module an import statement of `source` names, at any depth (a function's lazy imports too):
    `from stages import measure` names stages and stages.measure."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def test_the_parser_sees_every_form_of_import() -> None:
    source = "import stages.tools\nfrom stages import simulate\ndef f():\n    from stages.measure import run\n"
    assert {"stages.tools", "stages.simulate", "stages.measure"} <= imported_modules(source)


def test_commands_import_no_stage_module() -> None:
    stage_modules = {s.module for s in STAGES}
    found = {
        (str(path.relative_to(REPO)), m)
        for path in sorted((REPO / "commands").rglob("*.py"))
        for m in imported_modules(path.read_text()) & stage_modules
    }
    assert found == set(), f"commands importing a stage's module: {sorted(found)}"
