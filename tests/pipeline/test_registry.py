"""The registry is the single source of truth: names, sections, modules and dvc.yaml agree with it."""

from __future__ import annotations

import importlib
import re

from ruamel.yaml import YAML

from pipeline.dvcsync import module_deps, project_root, render
from pipeline.registry import ARTIFACTS, STAGES, get_stage
from schemas.params import Params
from tests.conftest import REPO


def test_names_sections_modules_and_artifacts_are_consistent() -> None:
    outputs = [k for s in STAGES for k in s.outputs]
    assert len(outputs) == len(set(outputs)), "an artifact has two writers"
    for s in STAGES:
        assert re.fullmatch(r"[a-z]+(-[a-z]+)*(@[a-z0-9-]+)?", s.name)
        for section in s.sections:
            assert re.fullmatch(r"[a-z_]+", section) and section in Params.model_fields
        assert callable(importlib.import_module(s.module).run)
        for key in (*s.inputs, *s.outputs):
            assert key in ARTIFACTS
        for key in s.inputs:
            assert key in outputs, f"{s.name} reads {key}, which no stage writes"
    for ref in ARTIFACTS.values():
        assert ref.path.startswith("artifacts/")
        assert ref.kind != "zarr" or ref.spec is not None


def test_committed_dvc_yaml_is_the_rendered_registry() -> None:
    assert (REPO / "dvc.yaml").read_text() == render()
    doc = YAML(typ="safe").load(render())
    assert list(doc["stages"]) == [s.name for s in STAGES]
    for s in STAGES:
        entry = doc["stages"][s.name]
        if s.variants:
            assert list(entry["foreach"]) == list(s.variants)
            entry = entry["do"]
        assert entry["cmd"] == f"scf run stage {s.name}" + ("@${key}" if s.variants else "")
        assert f"{s.module.replace('.', '/')}.py" in entry["deps"]


def test_code_deps_follow_imports_but_not_the_wiring() -> None:
    deps = module_deps(["stages.tools"], project_root())
    assert "physics/tools.py" in deps and "stages/tools_codec.py" in deps and "pipeline/store/writing.py" in deps
    assert "pipeline/registry.py" not in deps and "pipeline/cli.py" not in deps
    assert "physics/scene.py" not in deps  # tools does not simulate


def test_dvc_accepts_the_generated_file() -> None:
    import os
    import subprocess
    import sys
    from pathlib import Path

    dvc = str(Path(sys.executable).parent / "dvc")
    res = subprocess.run(
        [dvc, "stage", "list"], cwd=REPO, capture_output=True, text=True, env=dict(os.environ, DVC_NO_ANALYTICS="1")
    )
    assert res.returncode == 0, res.stderr
    for name in ("tools", "label-real", "train@aligned", "train@ncf"):
        assert name in res.stdout


def test_variants_and_what_they_read_have_one_source() -> None:
    """schemas/variants.py names the variants and their lineage; the domain's variants and the train stage's
    variant_inputs are derived from it, so the DAG reads exactly the models the training starts from."""
    from learning.variants import VARIANTS as TRAINED
    from schemas.variants import VARIANTS as NAMES

    train = get_stage("train@aligned")
    assert tuple(TRAINED) == NAMES == train.variants
    assert train.variant_inputs == {v.name: (v.init_from,) for v in TRAINED.values() if v.init_from}
