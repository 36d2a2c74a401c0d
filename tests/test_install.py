"""The install contract: every package the code imports is declared directly in pyproject.toml, and
requirements.lock pins every declared package (and everything they pull in) to one exact version that
satisfies the declaration. `make setup` installs the lock; `make lock` refreshes it."""

from __future__ import annotations

import ast
import functools
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO = Path(__file__).resolve().parent.parent
LOCAL = {"pipeline", "schemas", "stages", "physics", "learning", "commands", "report", "worlds", "tests", "bench"}
RUNTIME_DIRS = (
    "pipeline",
    "schemas",
    "stages",
    "physics",
    "learning",
    "commands",
    "report",
    "worlds",
)  # what `scf` runs
DEV_DIRS = ("tests", "bench")  # may also use the dev extra


def _project() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


def _declared(*groups: str) -> set[str]:
    project = _project()
    reqs = list(project["dependencies"])
    for g in groups:
        reqs += project["optional-dependencies"][g]
    return {canonicalize_name(Requirement(r).name) for r in reqs}


def _imports(dirs: tuple[str, ...]) -> dict[str, str]:
    """Top-level third-party module -> one file importing it, over every .py under dirs."""
    found: dict[str, str] = {}
    for d in dirs:
        for path in sorted((REPO / d).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in LOCAL and top not in sys.stdlib_module_names and top != "__future__":
                        found.setdefault(top, str(path.relative_to(REPO)))
    return found


@functools.cache
def _module_distributions() -> dict[str, list[str]]:
    return md.packages_distributions()  # reads every installed distribution's file list: once


def _distribution(module: str) -> set[str]:
    dists = _module_distributions().get(module)
    if not dists:
        pytest.fail(f"{module!r} is imported but no installed distribution provides it")
    return {canonicalize_name(d) for d in dists}


@pytest.mark.parametrize(("dirs", "groups"), [(RUNTIME_DIRS, ()), (RUNTIME_DIRS + DEV_DIRS, ("dev",))])
def test_every_imported_package_is_declared(dirs: tuple[str, ...], groups: tuple[str, ...]) -> None:
    declared = _declared(*groups)
    missing = {m: f for m, f in _imports(dirs).items() if not (_distribution(m) & declared)}
    assert not missing, (
        f"imported but not declared in pyproject.toml ({', '.join(groups) or 'dependencies'}): {missing}"
    )


def _lock() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (REPO / "requirements.lock").read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line)
        if m:
            pins[canonicalize_name(m.group(1))] = m.group(2)
        elif line.strip() and not line.lstrip().startswith("#"):
            pytest.fail(f"requirements.lock: not an exact pin: {line!r}")
    return pins


def test_the_lock_pins_every_declared_package_within_its_range() -> None:
    pins = _lock()
    project = _project()
    for spec in project["dependencies"] + project["optional-dependencies"]["dev"]:
        req = Requirement(spec)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is declared in pyproject.toml but not pinned in requirements.lock"
        assert req.specifier.contains(Version(pins[name]), prereleases=True), (
            f"requirements.lock pins {req.name}=={pins[name]}, outside pyproject.toml's {req.specifier}"
        )
    assert Version(pins["torch"]).local == "cpu", "the lock must keep the CPU build of torch"


def test_the_installed_environment_is_the_lock() -> None:
    """What the tests run on is what `make setup` installs (run `make setup` after `make lock`)."""
    pins = _lock()
    wrong = {}
    for name, version in pins.items():
        try:
            have = md.version(name)
        except md.PackageNotFoundError:
            wrong[name] = (version, None)
            continue
        if Version(have) != Version(version):
            wrong[name] = (version, have)
    assert not wrong, f"installed versions differ from requirements.lock (locked, installed): {wrong}"
