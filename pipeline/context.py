"""What a stage's `run(ctx)` sees: its params, its inputs (validated), writers for its outputs.

`run_stage` owns the lifecycle: params are validated before anything is touched, outputs are built in
a private staging dir, provenance is stamped, and only a stage that returns cleanly gets committed.
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

import pipeline
from pipeline.errors import SchemaError, UserError
from pipeline.memory import retain_freed_memory
from pipeline.params import load_params
from pipeline.registry import ArtifactRef, Stage, artifact, get_stage
from pipeline.runtime import item_rng
from pipeline.store import (
    Artifact,
    ArtifactWriter,
    FileLock,
    Staging,
    artifact_lock,
    content_hash,
    open_artifact,
    recover,
)
from schemas.params import Params

ARTIFACTS_DIR = "artifacts"
SectionT = TypeVar("SectionT")
_KIND_WORDS = {"zarr": "zarr", "json": "JSON", "file": "file", "dir": "directory"}


@dataclass
class StageContext:
    stage: Stage
    params: Params
    params_path: Path
    root: Path
    staging: Staging
    inputs_seen: dict[str, dict[str, str]] = field(default_factory=dict)
    writers: dict[str, ArtifactWriter] = field(default_factory=dict)
    documents: dict[str, dict[str, Any]] = field(default_factory=dict)
    directories: dict[str, Path] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)  # run-time options from the CLI (e.g. device)
    notes: dict[str, Any] = field(default_factory=dict)  # what the run skipped or flagged, for the provenance
    pins: dict[str, FileLock] = field(default_factory=dict)  # shared locks on the inputs read, held to the end
    streams: Mapping[str, int] = field(default_factory=dict)  # the stage module's RNG_STREAMS (see `rng`)

    def unpin(self) -> None:
        for lock in self.pins.values():
            lock.release()
        self.pins.clear()

    def note(self, key: str, value: Any) -> None:
        """Record something a reader of the outputs must know (e.g. empty episodes skipped) in their provenance."""
        self.notes[key] = value

    def section_as(self, model: type[SectionT]) -> SectionT:
        """The stage's own params section, typed: `ctx.section_as(TrainParams)`. The registry names the section
        and `model` says what it is, checked here, so a misspelt field is a type checker's error, not a run's."""
        value = getattr(self.params, self.stage.section) if self.stage.section else None
        if not isinstance(value, model):
            raise TypeError(
                f"stage {self.stage.name}: its params section {self.stage.section!r} is "
                f"{type(value).__name__}, not {model.__name__}"
            )
        return value

    @property
    def seed(self) -> int:
        return self.params.seed

    def rng(self, stream: int | str, index: int = 0) -> np.random.Generator:
        """A generator of the stage's family (`item_rng(seed, stage, i)`): ctx.rng(e) is item e of a per-item
        stream (episode e, tool i); ctx.rng("name", i) is item i of a stream the stage module names in its
        RNG_STREAMS table (name -> first index), so a draw says what it is for and each keeps its bytes."""
        if isinstance(stream, str):
            if stream not in self.streams:
                raise RuntimeError(
                    f"stage {self.stage.name}: no random stream {stream!r} in {self.stage.module}."
                    f"RNG_STREAMS (it has: {', '.join(self.streams) or 'none'})"
                )
            stream = self.streams[stream] + index
        elif index:
            raise TypeError("ctx.rng(i) takes one index; a second is for a named stream")
        return item_rng(self.seed, self.stage.name, stream)

    def read(self, key: str) -> Artifact:
        ref = artifact(key)
        if ref.spec is None:
            raise RuntimeError(f"{key} is not a zarr artifact")
        return open_artifact(self._declared_input(key), ref.spec)

    def _declared_input(self, key: str) -> Path:
        """The one guard of every read: the stage must declare what it reads (then `_input`)."""
        if key not in self.stage.inputs:
            raise RuntimeError(f"stage {self.stage.name} reads {key!r} but does not declare it as an input")
        return self._input(key)

    def _declared_output(self, key: str, kind: str) -> ArtifactRef:
        """The one guard of every write: the stage must declare the output, of this kind."""
        ref = artifact(key)
        if key not in self.stage.outputs or ref.kind != kind:
            raise RuntimeError(f"stage {self.stage.name} does not declare the {_KIND_WORDS[kind]} output {key!r}")
        return ref

    def _input(self, key: str, variant: str | None = None) -> Path:
        """Check an input exists and record its content hash for the provenance."""
        rel = self.stage.path(key, variant)
        path = self.root / rel
        if str(path) not in self.pins:
            # pinned before it is hashed and read: an upstream commit of this input waits for the end of this
            # run, so the provenance hash is of exactly what the run reads
            lock = artifact_lock(self.root / ARTIFACTS_DIR, path)
            lock.acquire(exclusive=False, blocking=True)
            self.pins[str(path)] = lock
        if not path.exists():
            raise UserError(
                f"{rel}: input of stage {self.stage.run_name} is missing; run the stage that writes it first"
            )
        self.inputs_seen[key if variant is None else f"{key}@{variant}"] = {"path": rel, "hash": content_hash(path)}
        return path

    def read_variant_dir(self, key: str, variant: str) -> Path:
        """A variant's output this stage reads (declared in `variant_inputs` or `every_variant`)."""
        if (
            variant not in self.stage.variant_inputs.get(self.stage.variant or "", ())
            and key not in self.stage.every_variant
        ):
            raise RuntimeError(f"{self.stage.run_name} does not declare that it reads {key}@{variant}")
        return self._input(key, variant)

    def read_text(self, key: str) -> str:
        """A plain-file input (e.g. a markdown table)."""
        return self._declared_input(key).read_text()

    def read_file(self, key: str) -> Path:
        """A plain-file input's path (e.g. model weights; its content hash goes into the provenance)."""
        return self._declared_input(key)

    def read_dir(self, key: str) -> Path:
        """A directory input (its content hash goes into the provenance)."""
        return self._declared_input(key)

    def output_dir(self, key: str) -> Path:
        """A directory output, built in staging and committed with the rest."""
        self._declared_output(key, "dir")
        path = self.staging.path_for(self.root / self.stage.path(key))
        path.mkdir(parents=True)
        self.directories[key] = path
        return path

    def read_json(self, key: str) -> dict[str, Any]:
        """A JSON artifact input (its content hash goes into the provenance like any other input)."""
        return json.loads(self._declared_input(key).read_text())

    def read_variant_json(self, key: str, variant: str) -> dict[str, Any]:
        return json.loads(self.read_variant_dir(key, variant).read_text())

    def write_json(self, key: str, document: dict[str, Any]) -> None:
        """A JSON artifact output; written with the provenance under `scf` when the stage commits —
        except metrics, which stay flat numbers for `dvc metrics` (their provenance is in the stage's
        other outputs)."""
        self._declared_output(key, "json")
        self.documents[key] = document

    def output_file(self, key: str) -> Path:
        """A plain file output (e.g. a markdown table), built in staging and committed with the rest."""
        self._declared_output(key, "file")
        path = self.staging.path_for(self.root / self.stage.path(key))
        self.directories[key] = path
        return path

    def writer(self, key: str) -> ArtifactWriter:
        ref = self._declared_output(key, "zarr")
        if ref.spec is None:
            raise RuntimeError(f"{key} is a zarr artifact without a schema (pipeline/registry.py)")
        w = ArtifactWriter(self.staging.path_for(self.root / self.stage.path(key)), ref.spec)
        self.writers[key] = w
        return w

    def provenance(self, key: str) -> dict[str, Any]:
        spec = artifact(key).spec
        sections = {s: getattr(self.params, s).model_dump(mode="json") for s in self.stage.sections}
        prov = {
            "stage": self.stage.run_name,
            "schema": {"name": spec.name, "version": spec.version} if spec else None,
            "params": {"seed": self.seed, **sections},
            "inputs": dict(sorted(self.inputs_seen.items())),
            "package_version": pipeline.__version__,
        }
        if self.notes:  # only when there is something to say: a clean run's bytes stay as they were
            prov["notes"] = dict(sorted(self.notes.items()))
        return prov


def run_stage(
    name: str, params_path: Path | str = "params.yaml", root: Path | str = ".", options: dict[str, Any] | None = None
) -> list[Path]:
    """Run one stage now; returns the committed output paths."""
    stage = get_stage(name)
    retain_freed_memory()  # a stage is a short process with a repeating footprint (pipeline/memory.py)
    root = Path(root).resolve()
    params_path = Path(params_path) if Path(params_path).is_absolute() else root / params_path
    params = load_params(params_path)
    artifacts_dir = root / ARTIFACTS_DIR
    artifacts_dir.mkdir(exist_ok=True)
    # one run of a stage at a time: two would both commit and the last would silently win
    lock = FileLock(artifacts_dir, f"stage-{stage.run_name}")
    if not lock.acquire(exclusive=True, blocking=False):
        raise UserError(
            f"stage {stage.run_name}: expected no other run of it, found one running ({lock.holder()}; "
            f"lock {os.path.relpath(lock.path)}); wait for it to finish or stop it"
        )
    try:
        lock.write_holder(f"pid {os.getpid()}, stage {stage.run_name}")
        return _run_locked(stage, params, params_path, root, artifacts_dir, options)
    finally:
        lock.release()


def _run_locked(
    stage: Stage, params: Params, params_path: Path, root: Path, artifacts_dir: Path, options: dict[str, Any] | None
) -> list[Path]:
    recover(artifacts_dir)
    module = importlib.import_module(stage.module)  # by name: listing the DAG imports no stage
    run: Callable[[StageContext], None] = module.run
    staging = Staging(artifacts_dir, stage.run_name.replace("@", "-"))
    ctx = StageContext(
        stage=stage,
        params=params,
        params_path=params_path,
        root=root,
        staging=staging,
        options=dict(options or {}),
        streams=stage.rng_streams(),
    )
    try:
        run(ctx)
        for key in stage.outputs:
            if key not in ctx.writers and key not in ctx.documents and key not in ctx.directories:
                raise SchemaError(f"stage {stage.name} finished without writing its output {key!r}")
        for key, w in ctx.writers.items():
            w.finalize(ctx.provenance(key))
        for key, doc in ctx.documents.items():
            body = doc if key in stage.metrics else {**doc, "scf": ctx.provenance(key)}
            text = json.dumps(body, indent=2, sort_keys=True, default=float)
            staging.path_for(root / stage.path(key)).write_text(text + "\n")
        ctx.unpin()  # before the commit: a stage never reads what it writes, but its outputs' locks are free
        staging.commit()
    except BaseException:
        staging.discard()
        raise
    finally:
        ctx.unpin()
    return [root / stage.path(k) for k in stage.outputs]
