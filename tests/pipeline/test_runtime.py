"""iter_items: results in item order under every scheduler, items pulled lazily, a bounded window."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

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
        _square, items, label="m")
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
