"""The SCField view: a slider frame per exported frame, part and contact colourings, force arrows on the same axes."""

from __future__ import annotations

import numpy as np
import pytest

from report.fields_view import episode_view
from report.html import figure_div


def _episode(frames: int = 3, points: int = 8) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-0.05, 0.05, (frames, points, 3))
    part = rng.integers(0, 2, (frames, points))
    prob = rng.uniform(0, 1, (frames, points))
    force = np.zeros((frames, points, 3))
    force[:, 0] = [0.0, 0.0, 1.0]  # one arrow a frame
    return xyz, part, prob, force, np.arange(frames) * 0.1


def test_a_frame_per_step_with_both_colourings_and_the_arrows() -> None:
    xyz, part, prob, force, t = _episode()
    fig = episode_view(xyz, part, ["handle", "blade"], prob, force, t, title="e")
    assert len(fig.frames) == 3 and len(fig.layout.sliders[0].steps) == 3
    assert [s.label for s in fig.layout.sliders[0].steps] == ["0.00 s", "0.10 s", "0.20 s"]
    by_part, by_contact, arrows = fig.frames[1].data
    assert list(by_part.text) == [["handle", "blade"][p] for p in part[1]]
    np.testing.assert_allclose(by_contact.marker.color, prob[1], atol=1e-5)
    assert len(arrows.x) == 3 and arrows.x[2] is None  # one shaft: point, tip, break
    assert arrows.z[1] > arrows.z[0]  # along +z, the force's direction
    assert fig.data[0].visible is not False and fig.data[1].visible is False
    assert "Plotly.animate" not in figure_div(fig, div_id="x")  # waits for the reader


def test_no_frames_is_refused() -> None:
    xyz, part, prob, force, t = _episode(frames=0)
    with pytest.raises(ValueError, match="at least one frame"):
        episode_view(xyz, part, ["a", "b"], prob, force, t, title="e")
