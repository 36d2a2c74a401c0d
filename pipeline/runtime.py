"""Where the work runs: dask, with the scheduler chosen by SCF_DASK_ADDRESS at run time.

  unset        local process pool (one worker per core; pybullet and FPS loops hold the GIL)
  sync         synchronous, in this process (debugging, profiling)
  threads      local thread pool
  tcp://...    that dask.distributed cluster (workers share the repository's filesystem)

Every item gets its own seed derived from the global seed, the stage and the item index, and results
come back in item order, so no output byte depends on the scheduler.
"""

from __future__ import annotations

import os
import uuid
import zlib
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any, TypeVar

import dask
import numpy as np
from dask.callbacks import Callback
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pipeline.errors import UserError

T = TypeVar("T")
ENV = "SCF_DASK_ADDRESS"


def scheduler_name() -> str:
    addr = os.environ.get(ENV, "").strip()
    if not addr:
        return "processes"
    if addr in {"sync", "synchronous"}:
        return "sync"
    if addr == "threads":
        return "threads"
    if "://" in addr:
        return "distributed"
    raise UserError(f"{ENV}: expected unset, 'sync', 'threads' or a scheduler address like tcp://host:8786, found {addr!r}")


@lru_cache(maxsize=4)
def _client(address: str) -> Any:
    from distributed import Client

    return Client(address, set_as_default=False)


def item_rng(seed: int, stage: str, index: int) -> np.random.Generator:
    """The generator of item `index` of `stage`: independent of every other item and of the scheduler."""
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(zlib.crc32(stage.encode()), index)))


class _TaskProgress(Callback):
    """Advances a rich progress bar as tasks finish on a local dask scheduler."""

    def __init__(self, progress: Progress, task: Any) -> None:
        super().__init__()
        self._progress, self._task = progress, task

    def _posttask(self, key: Any, result: Any, dsk: Any, state: Any, id: Any) -> None:  # noqa: A002
        if isinstance(key, tuple) and key and str(key[0]).startswith("scf-item"):
            self._progress.advance(self._task)


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=False
    )


def map_items(fn: Callable[..., T], items: Sequence[Any], *, label: str, **kwargs: Any) -> list[T]:
    """fn(item, **kwargs) for every item, in parallel under the configured scheduler; results in item order."""
    if not items:
        return []
    name = scheduler_name()
    # keys unique to this call: a distributed scheduler treats equal keys as the same result, and would hand
    # back a previous call's item still held in its memory
    token = f"scf-item-{uuid.uuid4().hex}"
    delayed = [dask.delayed(fn, pure=False)(item, **kwargs, dask_key_name=(token, i)) for i, item in enumerate(items)]
    with _progress() as progress:
        task = progress.add_task(label, total=len(items))
        if name == "distributed":
            client = _client(os.environ[ENV].strip())
            futures = client.compute(delayed)
            results = []
            for fut in futures:  # in item order; the bar still moves as the cluster finishes them
                results.append(fut.result())
                progress.advance(task)
            return results
        with _TaskProgress(progress, task):
            kw: dict[str, Any] = {"scheduler": name}
            if name == "processes":
                kw["num_workers"] = min(len(items), os.cpu_count() or 1)
            return list(dask.compute(*delayed, **kw))
