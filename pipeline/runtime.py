"""Where the work runs: dask, with the scheduler chosen by SCF_DASK_ADDRESS at run time.

  unset        local process pool (one worker per core, at most SCF_STAGE_WORKERS; one worker runs in this
               process; pybullet and FPS loops hold the GIL)
  sync         synchronous, in this process (debugging, profiling)
  threads      local thread pool
  tcp://...    that dask.distributed cluster (workers share the repository's filesystem)

Every item gets its own seed derived from the global seed, the stage and the item index, and results
come back in item order, so no output byte depends on the scheduler.
"""

from __future__ import annotations

import collections
import os
import uuid
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from functools import lru_cache
from typing import Any, TypeVar

import dask
import numpy as np
from dask.callbacks import Callback
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)

from pipeline.errors import UserError

T = TypeVar("T")
ENV = "SCF_DASK_ADDRESS"
#: the cores a stage's local pool may use, set by `scf run` for a stage it starts beside others: one core
#: left is one worker, and one worker runs in this process (a pool's start-up and pickling are pure cost)
WORKERS_ENV = "SCF_STAGE_WORKERS"


def local_workers(items: int | None = None) -> int:
    """Workers of a local pool: one per core, at most SCF_STAGE_WORKERS and at most one per item."""
    n = os.cpu_count() or 1
    cap = os.environ.get(WORKERS_ENV, "").strip()
    if cap:
        if not cap.isdigit() or int(cap) < 1:
            raise UserError(f"{WORKERS_ENV}: expected a whole number of workers >= 1, found {cap!r}")
        n = min(n, int(cap))
    return max(1, min(n, items)) if items is not None else n


def _scheduler_for(items: int | None) -> str:
    """The scheduler of a map of `items`: a local process pool of one worker is this process instead."""
    name = scheduler_name()
    return "sync" if name == "processes" and local_workers(items) == 1 else name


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
    raise UserError(
        f"{ENV}: expected unset, 'sync', 'threads' or a scheduler address like tcp://host:8786, found {addr!r}"
    )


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

    def _posttask(
        self, key: Any, result: Any, dsk: Any, state: Any, id: Any
    ) -> None:  # dask's callback names its argument `id`
        if isinstance(key, tuple) and key and str(key[0]).startswith("scf-item"):
            self._progress.advance(self._task)


def progress_bar() -> Progress:
    """The progress bar every long step of a stage shows (label, bar, done/total, elapsed)."""
    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=False
    )


def map_items(fn: Callable[..., T], items: Sequence[Any], *, label: str, **kwargs: Any) -> list[T]:
    """fn(item, **kwargs) for every item, in parallel under the configured scheduler; results in item order."""
    if not items:
        return []
    name = _scheduler_for(len(items))
    # keys unique to this call: a distributed scheduler treats equal keys as the same result, and would hand
    # back a previous call's item still held in its memory
    token = f"scf-item-{uuid.uuid4().hex}"
    delayed = [dask.delayed(fn, pure=False)(item, **kwargs, dask_key_name=(token, i)) for i, item in enumerate(items)]
    with progress_bar() as progress:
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
                kw |= {"num_workers": local_workers(len(items)), "initializer": _worker_initializer()}
            return list(dask.compute(*delayed, **kw))


def _apply(fn: Callable[..., T], item: Any, kwargs: dict[str, Any]) -> T:
    """fn(item, **kwargs) on a cluster worker (kwargs kept apart from Client.submit's own keywords)."""
    return fn(item, **kwargs)


def _call_pickled(payload: bytes) -> Any:
    """Worker side of iter_items' local pools: cloudpickle carries fn and kwargs as dask's own pool does."""
    import cloudpickle

    fn, item, kwargs = cloudpickle.loads(payload)
    return fn(item, **kwargs)


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Worker initializer: the kernel SIGKILLs this process when its parent dies (prctl PR_SET_PDEATHSIG).

    Without it a SIGKILL of `scf run stage ...` leaves its pool workers (~250 MB each) running their
    queued items for minutes. The signal fires when the parent *thread* that started the worker exits;
    pools are started from the stage's own thread. If the parent died before this ran, exit at once.
    """
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: nothing to arm (the pool's own shutdown still applies)
            pass
    if os.getppid() != parent:
        os._exit(1)


def _worker_initializer() -> Callable[[], None]:
    import functools

    return functools.partial(die_with_parent, os.getpid())


def _local_pool(name: str, workers: int) -> Executor:
    if name == "threads":
        return ThreadPoolExecutor(workers)
    import multiprocessing

    # the context dask's local process scheduler uses (spawn by default: pybullet/open3d state is not forked)
    return ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context(dask.config.get("multiprocessing.context", "spawn")),
        initializer=_worker_initializer(),
    )


def iter_items(
    fn: Callable[..., T],
    items: Iterable[Any],
    *,
    label: str,
    total: int | None = None,
    window: int | None = None,
    **kwargs: Any,
) -> Iterator[T]:
    """fn(item, **kwargs) for every item, yielded in item order, with at most `window` items in flight.

    The streaming form of map_items: items are pulled from the iterable only as slots free up and each result
    is handed back as soon as it and all earlier ones are done, so inputs, tasks and results in memory stay
    bounded by the window (default 4 per worker), not by the number of items. Same scheduler choice and the
    same bytes as map_items: results never depend on where or in what order the items ran.
    """
    name = _scheduler_for(total)
    with progress_bar() as progress:
        task = progress.add_task(label, total=total)
        if name == "sync":
            for item in items:
                out = fn(item, **kwargs)
                progress.advance(task)
                yield out
            return
        if name == "distributed":
            client = _client(os.environ[ENV].strip())
            workers = max(1, sum(client.nthreads().values()))
            token = f"scf-item-{uuid.uuid4().hex}"  # keys unique to this call (see map_items)

            def submit(i: int, item: Any) -> Any:
                return client.submit(_apply, fn, item, kwargs, key=f"{token}-{i}", pure=False)
        else:
            workers = local_workers(total)
            pool = _local_pool(name, workers)
            if name == "threads":

                def submit(i: int, item: Any) -> Future:
                    return pool.submit(fn, item, **kwargs)
            else:
                import cloudpickle

                def submit(i: int, item: Any) -> Future:
                    return pool.submit(_call_pickled, cloudpickle.dumps((fn, item, kwargs)))

        limit = window or 4 * workers
        pending: collections.deque = collections.deque()
        try:
            for i, item in enumerate(items):
                pending.append(submit(i, item))
                if len(pending) >= limit:  # the head first: results leave in item order
                    yield pending.popleft().result()
                    progress.advance(task)
            while pending:
                yield pending.popleft().result()
                progress.advance(task)
        finally:
            for fut in pending:
                fut.cancel()
            if name != "distributed":
                pool.shutdown(wait=True, cancel_futures=True)
