"""Shared fixtures: tiny params files and a tiny tools artifact built once per session."""

from __future__ import annotations

import contextlib
import os
import shutil
import zlib
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline.cpu import pin

pin()  # before numpy or torch load (pyproject's addopts keeps zarr's pytest plugin, which imports numpy, off)

REPO = Path(__file__).resolve().parent.parent

# pytest-xdist's workers start with COLUMNS=80 and LINES=24 in their environment; rich reads COLUMNS once, when a
# Console is made (pipeline.cli's, at import), so a CLI test's env={"COLUMNS": ...} would not reach it there
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("COLUMNS", "LINES"):
        os.environ.pop(_var, None)

TINY = {
    "seed": 7,
    "tools": {"per_category": 1, "dense_samples": 2048},
    "episodes": {"per_tool": 1},
    "measure": {"world": str(REPO / "worlds" / "tiny.yaml")},
    "train": {
        "sim": {"frames": 8, "epochs": 1, "batch": 4},
        "real": {"frames": 8, "epochs": 1, "batch": 4},
    },
    "evaluate": {"frames": 8, "bootstrap": 200, "batch": 8},
    "semantic": {"steps": 20, "batch": 4},
    "crayon_side": {"train_crayons": 1, "train_poses": 4, "trials": 3, "epochs": 5},
    # one scraper in the tiny tools: one demonstration on it, no unseen tools
    "policy": {
        "demos": {"seen_tools": 1, "episodes": 1},
        "scrape": {"steps": 30},
        "rollout": {"unseen_tools": 0, "seen_trials": 1, "unseen_trials": 0},
    },
}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def params_text(*overrides: dict) -> str:
    """A complete params.yaml (DVC needs every section present): defaults, then the tiny config, then overrides."""
    import io

    from ruamel.yaml import YAML

    from schemas.params import Params

    doc = Params().model_dump(mode="json")
    for over in (TINY, *overrides):
        doc = _merge(doc, over)
    buf = io.StringIO()
    YAML(typ="safe").dump(doc, buf)
    return buf.getvalue()


def write_params(path: Path, *overrides: dict) -> Path:
    path.write_text(params_text(*overrides))
    return path


# Heavy tests kept out of the default run so `make test` stays within 6 minutes on 2 cores; `make
# test-all` runs them. Each is listed with the default-run tests that still cover its path. (Marked here, beside
# the suite's other run policy, rather than in the owners' files; a @pytest.mark.slow there is equivalent.)
SLOW_ONLY = {
    "tests/diagnose/test_hidden_effects.py::test_null_world_accepts_nothing": (
        "the diagnose search on a world: test_planted_library_effect_is_found_and_closes_the_gap[*], "
        "tests/stages/test_diagnose_stage.py"
    ),
    # the policy stages on a tiny world (demos, three trainings, a rollout: a minute of one core); the claims suite
    # runs them, the default run keeps their parts (tests/learning/test_policy.py, tests/physics/test_policy_env.py)
    "tests/stages/test_policy_stages.py::test_demos_record_the_rig_stream_and_the_experts_actions": "the policy parts",
    "tests/stages/test_policy_stages.py::test_train_policy_trains_the_variants_asked_for_and_marks_the_others": (
        "the policy parts"
    ),
    "tests/stages/test_policy_stages.py::test_rollout_scores_every_policy_on_the_same_trials_and_repeats_its_bytes": (
        "the policy parts"
    ),
    "tests/stages/test_train_stage.py::test_an_ensemble_model_trains_evaluates_and_aligns_member_by_member": (
        "the ensemble's parts: tests/learning/test_ensemble.py, tests/learning/test_model_dir.py"
    ),
    "tests/diagnose/test_hidden_effects.py::test_registry_order_does_not_change_the_ranking": (
        "the ranking itself: test_planted_library_effect_is_found_and_closes_the_gap[*]"
    ),
    "tests/learning/test_overfit.py::test_four_frames_overfit_with_the_appendix_network": (
        "training the appendix network: tests/stages/test_train_stage.py, tests/learning/test_train.py"
    ),
    # the eight data stages twice, under sync and a two-worker LocalCluster (about 20 s of a core)
    "tests/integration/test_schedulers.py::test_sync_and_local_cluster_give_identical_bytes": (
        "the scheduler as a runtime setting: tests/pipeline/test_determinism.py (a process pool), "
        "tests/stages/test_diagnose_stage.py::test_same_bytes_under_the_process_scheduler"
    ),
    # a pipeline world (measure + replay, about a minute of one core): in the claims suite with its seed-202 twin
    "tests/diagnose/test_sweep.py::test_sweep_subset_never_names_a_wrong_effect[world-partial-slip-mixed-mu0.4-seed101]": (  # noqa: E501 - a test id is one string
        "the diagnose rules it exercises: tests/diagnose/test_lookalikes.py, the synthetic sweep subset"
    ),
}


# The claims suite (`make test-claims`, run by .ci/run after `make test`): the slow tests that guard what the docs
# claim. Every slow test but the planted-effect sweep; of the sweep, the two worlds of diagnose's partial-slip case
# (docs/diagnose.md) and a fixed slice of the synthetic cases (by a hash of the test's id, so it does not depend on
# collection order) stand for the whole, which `make test-all` and `python -m tests.diagnose.sweep` run.
CLAIMS_SWEEP_SLICE = 12  # one synthetic sweep case in CLAIMS_SWEEP_SLICE (about 20 s of a core each)
CLAIMS_SWEEP_WORLDS = (
    "mu0.4-seed101",
    "clean_world_at_mu_04_seed_202",
)  # pipeline worlds (a minute each) in the claims suite


def _claims(item: pytest.Item) -> bool:
    if item.path.name != "test_sweep.py":
        return True
    if "world" in item.nodeid:
        return any(key in item.nodeid for key in CLAIMS_SWEEP_WORLDS)
    return zlib.crc32(item.nodeid.encode()) % CLAIMS_SWEEP_SLICE == 0


@pytest.hookimpl(tryfirst=True)  # before the mark plugin deselects by -m
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.nodeid in SLOW_ONLY:
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("slow") is not None and _claims(item):
            item.add_marker(pytest.mark.claims)


@pytest.fixture(autouse=True)
def _synchronous_dask(monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process scheduler by default: tests that compare schedulers set SCF_DASK_ADDRESS themselves."""
    monkeypatch.setenv("SCF_DASK_ADDRESS", "sync")


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty working directory (the 'repository root' for a stage run) with a tiny params.yaml."""
    write_params(tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@contextlib.contextmanager
def _synchronous() -> Iterator[None]:
    """SCF_DASK_ADDRESS=sync for a session fixture (monkeypatch is function-scoped)."""
    old = os.environ.get("SCF_DASK_ADDRESS")
    os.environ["SCF_DASK_ADDRESS"] = "sync"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("SCF_DASK_ADDRESS", None)
        else:
            os.environ["SCF_DASK_ADDRESS"] = old


def _run_tiny(root: Path, stages: tuple[str, ...]) -> Path:
    from pipeline.context import run_stage

    write_params(root / "params.yaml")
    with _synchronous():
        for stage in stages:
            run_stage(stage, "params.yaml", root=root)
    return root


def _built_once(tmp_path_factory: pytest.TempPathFactory, name: str, stages: tuple[str, ...]) -> Path:
    """A root with `stages` run on the tiny config, built once per test run and copied for this process.

    Under pytest-xdist every worker is its own process with its own session fixtures; building the same
    artifacts in each would repeat the work, and sharing one root would let workers race on what tests run
    into it (train stages, replay). So the first worker builds it in the run's shared temp dir under a file
    lock, and every worker (or the only process without xdist) uses a private copy. The bytes are the same
    whichever process built them (the pipeline's determinism), and provenance records relative paths.
    """
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return _run_tiny(tmp_path_factory.mktemp(name), stages)
    from filelock import FileLock

    shared = tmp_path_factory.getbasetemp().parent / f"shared-{name}"
    with FileLock(f"{shared}.lock"):
        if not (shared / ".complete").is_file():
            shutil.rmtree(shared, ignore_errors=True)  # a worker that died half-way
            shared.mkdir()
            _run_tiny(shared, stages)
            (shared / ".complete").touch()
    root = tmp_path_factory.mktemp(name) / "root"
    shutil.copytree(shared, root, ignore=shutil.ignore_patterns(".complete"))
    return root


@pytest.fixture(scope="session")
def tiny_pipeline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A root with every data stage run on the tiny config (sim and the tiny world); train stages not run.
    Private to this process: tests may run further stages into it."""
    stages = ("tools", "simulate", "tactile", "label-prob", "label-force", "measure", "calibrate", "label-real")
    return _built_once(tmp_path_factory, "pipeline", stages)


@pytest.fixture(scope="session")
def semantic_inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A root with tools and measure run on the tiny config (the semantic stage's inputs), built once; copy it."""
    return _built_once(tmp_path_factory, "semantic-inputs", ("tools", "measure"))


@pytest.fixture(scope="session")
def tiny_tools(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """artifacts/tools.zarr of the tiny params, built once; copy it before modifying."""
    return _built_once(tmp_path_factory, "tiny", ("tools",)) / "artifacts" / "tools.zarr"


def copy_tree(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst
