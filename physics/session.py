"""Episodes on one session clock, and per-episode ragged offsets joined into one index over all frames."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from physics.scene import EpisodeRecord

SESSION_GAP = 1.0  # s between episodes on the session clock


def session_clock(records: Iterable[EpisodeRecord], record_hz: float) -> Iterator[tuple[EpisodeRecord, np.ndarray]]:
    """Each record with its times on one session clock: episodes back to back, SESSION_GAP apart (lazy)."""
    start = 0.0
    for r in records:
        yield r, r.t + start
        start += r.n_frames / record_hz + SESSION_GAP


def session_times(records: list[EpisodeRecord], record_hz: float) -> list[np.ndarray]:
    return [t for _, t in session_clock(records, record_hz)]


def concat_offsets(parts: list[np.ndarray]) -> np.ndarray:
    """Join per-episode ragged offsets (each starting at 0) into one offsets array over all frames."""
    out, base = [np.zeros(1, dtype=np.int64)], 0
    for off in parts:
        out.append(np.asarray(off[1:], dtype=np.int64) + base)
        base += int(off[-1])
    return np.concatenate(out)
