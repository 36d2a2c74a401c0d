"""`learning.label_quality`: a world's pseudo-labels against its oracle, per category, on all and on valid frames."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from learning.label_quality import label_quality


def test_label_quality_per_category_on_all_and_valid_frames() -> None:
    # 4 frames x 2 points; frames 0-1 scrapers, 2-3 crayons; the oracle: point 0 in contact with 1 N up
    o_prob = np.array([[1.0, 0.0]] * 4)
    o_force = np.zeros((4, 2, 3))
    o_force[:, 0, 2] = 1.0
    prob, force = o_prob.copy(), o_force.copy()
    prob[1], force[1] = 0.0, 0.0  # scraper frame 1: the labeller found nothing (and marked it invalid)
    force[2, 0, 2] = 2.0  # crayon frame 2: twice the force
    valid = np.array([True, False, True, True])
    rows = label_quality(prob, force, valid, o_prob, o_force, np.array([0, 0, 1, 1]), ["scraper", "crayon", "peeler"])
    scr, cray = rows
    assert [r["category"] for r in rows] == ["scraper", "crayon"]  # a category without frames has no row
    assert (scr["frames"], scr["valid"]) == (2, 1)
    assert scr["f1_all"] == pytest.approx(2 / 3) and scr["f1_valid"] == 1.0
    assert scr["force_nmse_all"] == pytest.approx(0.5) and scr["force_nmse_valid"] == 0.0  # one of two missed
    assert cray["f1_all"] == 1.0 and cray["force_nmse_all"] == pytest.approx(0.5)  # (2 - 1)² / mean of 1 over 2
    assert "gate_precision" not in scr  # without the gate's calls


def test_the_gate_is_scored_frame_by_frame_against_the_oracle_s_contact() -> None:
    """6 scraper frames, the oracle touching on 0-2; the gate calls 1-4: precision 2 / 4, recall 2 / 3. A category
    the gate never calls has no precision."""
    o_prob = np.zeros((8, 2))
    o_prob[:3, 0] = 1.0
    o_prob[6, 1] = 0.7
    called = np.array([False, True, True, True, True, False, False, False])
    zeros = np.zeros((8, 2, 3))
    cat = np.array([0] * 6 + [1] * 2)
    scr, cray = label_quality(o_prob, zeros, np.ones(8, bool), o_prob, zeros, cat, ["scraper", "crayon"], called)
    assert scr["gate_precision"] == pytest.approx(0.5) and scr["gate_recall"] == pytest.approx(2 / 3)
    assert np.isnan(cray["gate_precision"]) and cray["gate_recall"] == 0.0


def test_world_labels_needs_a_world_oracle(tmp_path, monkeypatch) -> None:
    from commands.cli import app

    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["world", "labels"])
    assert res.exit_code == 2 and "artifacts/real" in res.output
