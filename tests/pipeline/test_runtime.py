"""iter_items: results in item order under every scheduler, items pulled lazily, a bounded window."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from pipeline import runtime
from pipeline.errors import UserError
from pipeline.runtime import iter_items, map_items


def _square(x: int) -> int:
    return x * x


def _scaled(x: int, factor: int) -> int:
    return x * factor


@pytest.mark.parametrize("address", ["sync", "threads", ""])  # "" is the local process pool
def test_results_come_back_in_item_order(monkeypatch: pytest.MonkeyPatch, address: str) -> None:
    monkeypatch.setenv("SCF_DASK_ADDRESS", address)
    items = list(range(11))
    assert list(iter_items(_square, iter(items), label="t", total=len(items), window=3)) == map_items(
        _square, items, label="m"
    )
    assert list(iter_items(_scaled, items, label="t", factor=-2)) == [-2 * x for x in items]
    assert list(iter_items(_square, [], label="t")) == []


def test_items_are_pulled_only_as_the_window_frees(monkeypatch: pytest.MonkeyPatch) -> None:
    """At most `window` items are taken from the iterable ahead of the result being handed back."""
    monkeypatch.setenv("SCF_DASK_ADDRESS", "threads")
    pulled: list[int] = []

    def items() -> Iterator[int]:
        for i in range(20):
            pulled.append(i)
            yield i

    for k, out in enumerate(iter_items(_square, items(), label="t", window=4)):
        assert out == k * k
        assert len(pulled) <= k + 4 + 1


def test_a_local_cluster_streams_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        monkeypatch.setenv("SCF_DASK_ADDRESS", cluster.scheduler_address)
        assert list(iter_items(_scaled, range(9), label="t", window=2, factor=3)) == [3 * x for x in range(9)]
        assert list(iter_items(_square, range(9), label="t")) == [x * x for x in range(9)]  # fresh keys per call


def _pid(_: int) -> int:
    return os.getpid()


def test_a_stage_given_one_core_maps_in_its_own_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(runtime.ENV, "")  # the local process pool
    monkeypatch.setenv(runtime.WORKERS_ENV, "1")
    assert runtime.local_workers(8) == 1
    assert map_items(_pid, [0, 1, 2], label="pids") == [os.getpid()] * 3
    assert list(iter_items(_pid, [0, 1], label="pids", total=2)) == [os.getpid()] * 2
    monkeypatch.setenv(runtime.WORKERS_ENV, "2")
    assert runtime.local_workers(8) == min(2, os.cpu_count() or 1) and runtime.local_workers(1) == 1
    monkeypatch.setenv(runtime.WORKERS_ENV, "0")
    with pytest.raises(UserError, match="SCF_STAGE_WORKERS: expected a whole number of workers >= 1, found '0'"):
        runtime.local_workers()
