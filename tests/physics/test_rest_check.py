"""The rest-field check of diagnose: measured rest fields against the simulator's, per episode."""

from __future__ import annotations

import numpy as np

from physics.diagnose.rest import FLAG_SHARE, REMEDY, compare_rest, rest_statistics


def _recording(
    rng: np.random.Generator, episodes: int, depth: float, frames: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """Marker frames whose first 5 frames rest at a per-episode depth ~ N(depth, 50 µm), then a press."""
    offsets = np.arange(episodes + 1) * frames
    markers = np.zeros((episodes * frames, 2, 63, 3))
    for e in range(episodes):
        markers[offsets[e] : offsets[e + 1], ..., 2] = rng.normal(depth, 5e-5)
        markers[offsets[e] + 5 : offsets[e + 1], ..., 2] += 5e-4  # the press, after the rest frames
    return markers, offsets


def test_rest_statistics_are_the_first_frames_means() -> None:
    markers, offsets = _recording(np.random.default_rng(0), 3, 1e-3)
    stats = rest_statistics(lambda lo, hi: markers[lo:hi], np.append(offsets, offsets[-1]), 5)  # an empty episode
    assert stats.shape == (3, 3)
    np.testing.assert_allclose(stats[:, 0], markers[offsets[:-1], 0, 0, 2])  # the press is not in the rest
    np.testing.assert_allclose(stats[:, 1:], 0.0)


def test_a_rest_field_like_the_simulator_s_passes_and_one_off_its_range_is_flagged() -> None:
    rng = np.random.default_rng(1)
    sim = rest_statistics(lambda lo, hi, m=_recording(rng, 400, 1.1e-3)[0]: m[lo:hi], np.arange(401) * 12, 5)  # noqa: B008 - binds the recording
    like = rest_statistics(lambda lo, hi, m=_recording(rng, 40, 1.1e-3)[0]: m[lo:hi], np.arange(41) * 12, 5)  # noqa: B008 - binds the recording
    off = rest_statistics(lambda lo, hi, m=_recording(rng, 40, 2.3e-3)[0]: m[lo:hi], np.arange(41) * 12, 5)  # noqa: B008 - binds the recording
    same, other = compare_rest(sim, like), compare_rest(sim, off)
    assert not same["flag"] and same["remedy"] == {} and same["statistics"]["depth"]["outside"] < FLAG_SHARE
    assert other["flag"] and other["worst"] == "depth" and other["remedy"] == REMEDY
    assert other["statistics"]["depth"]["outside"] == 1.0
    lo, hi = other["statistics"]["depth"]["sim_range"]
    assert lo < 1.1e-3 < hi < 2.3e-3
