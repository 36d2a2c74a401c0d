"""dvc.yaml, derived from the stage registry; `--check` fails when the committed file has drifted.

A stage's code deps are its own module plus every project module it imports, transitively (found by
parsing imports, not by importing), plus the schema modules of its artifacts and its params section.
The wiring modules (registry, CLI, this file, the params aggregator) are not traversed: what they say
about a stage — its inputs, outputs and params — is already in the stage's dvc.yaml entry, so editing
them (say, adding a stage) must not rerun every stage.
"""

from __future__ import annotations

import ast
import difflib
import io
from functools import cache
from pathlib import Path

from ruamel.yaml import YAML

from pipeline.registry import STAGES, Stage, artifact

# the project's packages: the import-linter contracts' root_packages (tests/test_architecture.py)
PACKAGES = ("pipeline", "schemas", "stages", "physics", "learning", "report", "commands", "bench")
WIRING = frozenset({"pipeline.registry", "pipeline.cli", "pipeline.dvcsync", "schemas.params"})
HEADER = "# Generated from pipeline/registry.py by `scf dvc sync`; do not edit by hand.\n"


def project_root() -> Path:
    return Path(__file__).resolve().parent.parent


def module_file(module: str, root: Path) -> Path | None:
    base = root.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


@cache
def _imports(module: str, root: Path) -> tuple[str, ...]:
    """Project modules imported by `module` (absolute imports only; the project uses no relative ones)."""
    path = module_file(module, root)
    if path is None:
        return ()
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.split(".")[0] in PACKAGES and module_file(name, root) is not None:
                found.add(name)
    return tuple(sorted(found))


def module_deps(roots: list[str], root: Path) -> list[str]:
    """Files of `roots` and of every project module they import, transitively, with their packages' __init__."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen.add(mod)
        parts = mod.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # parent packages run on import
        if mod not in WIRING or mod in roots:
            todo.extend(_imports(mod, root))
    files = {module_file(m, root) for m in seen if m not in WIRING or m in roots}
    return sorted(str(f.relative_to(root)) for f in files if f is not None)


def stage_code_modules(stage: Stage) -> list[str]:
    from schemas.params import Params

    mods = [stage.module]
    mods += [m for k in (*stage.inputs, *stage.outputs) if (m := artifact(k).schema_module)]
    mods += [Params.model_fields[s].annotation.__module__ for s in stage.sections]
    return mods


def stage_entry(stage: Stage, root: Path) -> dict:
    """The dvc.yaml entry of a stage; a stage with variants becomes a `foreach` over them."""
    inputs = [stage.path(k) for k in stage.inputs] + stage.every_variant_paths()
    deps = module_deps(stage_code_modules(stage), root) + list(stage.extra_deps) + inputs
    entry: dict = {"cmd": f"scf run stage {stage.name}" + ("@${key}" if stage.variants else "")}
    if stage.variants:
        # a variant that builds on another (aligned on sim-only) depends on its output; the others name an
        # input they read anyway, so every item has the same keys
        entry["deps"] = deps + ["${item.reads}"]
    else:
        entry["deps"] = deps
    entry["params"] = ["seed", *stage.sections]
    outs = [stage.path(k) for k in stage.outputs if k not in stage.metrics and k not in stage.plots]
    if outs:
        entry["outs"] = outs
    if stage.metrics:
        entry["metrics"] = [{stage.path(k): {"cache": False}} for k in stage.metrics]
    if stage.plots:
        entry["plots"] = [{stage.path(k): {"cache": False, **_axes(k)}} for k in stage.plots]
    if not stage.variants:
        return entry
    reads = {v: next(iter(stage.built_on(v)), inputs[-1]) for v in stage.variants}
    return {"foreach": {v: {"reads": reads[v]} for v in stage.variants}, "do": entry}


def _axes(key: str) -> dict[str, str]:
    axes = artifact(key).axes
    return {"x": axes[0], "y": axes[1]} if axes else {}


def render(root: Path | None = None) -> str:
    root = root or project_root()
    doc = {"stages": {s.name: stage_entry(s, root) for s in STAGES}}
    yaml = YAML()
    yaml.default_flow_style = False
    yaml.indent(mapping=2, sequence=4, offset=2)
    buf = io.StringIO()
    yaml.dump(doc, buf)
    return HEADER + buf.getvalue()


def diff(path: Path, root: Path | None = None) -> str:
    """Unified diff from the file on disk to the generated text; empty when in sync."""
    want = render(root)
    have = path.read_text() if path.is_file() else ""
    return "".join(difflib.unified_diff(have.splitlines(True), want.splitlines(True), str(path), "generated"))
