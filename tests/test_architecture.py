"""The layers of pyproject.toml's import-linter contracts hold, and deliberate violations break them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("bench", "commands", "stages", "report", "pipeline", "learning", "physics", "schemas")
LINT = Path(sys.executable).parent / "lint-imports"


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    # the root's own packages first on the path (grimp finds them by import); wide lines, no wrapped names
    env = {"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin", "COLUMNS": "300"}
    return subprocess.run(
        [str(LINT), "--no-cache", "--config", str(root / "pyproject.toml")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
    )


def test_the_layers_hold() -> None:
    res = _lint(REPO)
    assert res.returncode == 0 and "Contracts: 4 kept, 0 broken." in res.stdout, res.stdout + res.stderr


def test_deliberate_violations_break_each_contract(tmp_path: Path) -> None:
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    # the engine importing the domain, and the domain importing a stage (a layer below importing one above),
    # which also reaches the engine through the stage: three contracts broken, only no-plotly kept
    for module, line in (
        ("pipeline/errors.py", "import physics.rotations"),
        ("physics/rotations.py", "import stages.common"),
    ):
        target = tmp_path / module
        target.write_text(target.read_text() + f"\n{line}  # the violation under test\n")
    res = _lint(tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "Contracts: 1 kept, 3 broken." in res.stdout, res.stdout
    assert "pipeline.errors -> physics.rotations" in res.stdout and "physics.rotations -> stages.common" in res.stdout


def test_dvc_sync_traverses_every_layer() -> None:
    """dvc.yaml's code deps follow imports within the project's packages: the same packages as the layers."""
    import tomllib

    from pipeline.dvcsync import PACKAGES as TRAVERSED

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    assert set(TRAVERSED) == set(config["root_packages"]) == set(PACKAGES)
