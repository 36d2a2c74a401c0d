"""learning.crayon_side: Wilson intervals and Fisher's test against known values, the scan's truth, the
semantic field's decision rule, a policy that learns the side from an oracle field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learning.crayon_side import (
    PolicyConfig,
    ScanConfig,
    crayons,
    decide,
    disjoint_tip_dims,
    oracle_side,
    policy_inputs,
    principal_frame,
    scan,
    train_policy,
)
from physics.stats import fisher_p, wilson_interval
from physics.tools import PART_NAMES
from schemas.params.tools import ToolsParams

TIP = PART_NAMES.index("tip")
TOOLS = ToolsParams(points=128, dense_samples=2048)
SEEN = {k: tuple(v) for k, v in TOOLS.crayon.model_dump().items()}


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        (0, 10, 0.0, 0.2775),  # 0/10, 10/10: Newcombe (1998) Table I; 5/10, 29/30: worked by hand with z = 1.96
        (10, 10, 0.7225, 1.0),
        (5, 10, 0.2366, 0.7634),
        (29, 30, 0.8333, 0.9941),
    ],
)
def test_wilson_intervals_match_published_values(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_a_wilson_interval_of_no_trials_is_nan() -> None:
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_fisher_is_one_for_equal_tables_and_symmetric_in_its_two_arms() -> None:
    assert fisher_p(5, 10, 5, 10) == pytest.approx(1.0)
    assert fisher_p(10, 10, 0, 10) == pytest.approx(2 / math.comb(20, 10))  # the two extreme tables of 20
    assert fisher_p(28, 30, 12, 30) == pytest.approx(fisher_p(12, 30, 28, 30))
    assert fisher_p(28, 30, 12, 30) < 1e-4 < fisher_p(19, 30, 12, 30) < 1.0


def test_unseen_tip_ranges_must_leave_the_seen_ones() -> None:
    assert disjoint_tip_dims({**SEEN, "tip_length": (0.018, 0.028)}, SEEN) == ["tip_length"]
    assert disjoint_tip_dims({**SEEN, "tip_length": (0.014, 0.028)}, SEEN) == []


def test_the_field_rule_approaches_the_end_away_from_the_tip() -> None:
    z = np.linspace(0.0, 0.1, 50)
    points = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=-1)[None]
    tip_low = (z < 0.01).astype(float)[None]
    assert oracle_side(points, tip_low).tolist() == [True]  # tip at -z: approach +z
    assert oracle_side(points, tip_low[:, ::-1]).tolist() == [False]


def test_the_principal_frame_is_right_handed_with_the_long_axis_last() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) * [0.002, 0.005, 0.05]
    f = principal_frame(pts)
    assert abs(f[2] @ [0, 0, 1]) > 0.99 and np.linalg.det(f) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def scans():
    tools = crayons(SEEN, 2, TOOLS, np.random.default_rng(1))
    return scan(tools, np.repeat([0, 1], 24), ScanConfig(), np.random.default_rng(2))


def test_scans_are_one_sided_and_their_truth_is_where_the_true_tip_is_not(scans) -> None:
    assert 0 < scans.handle_high.sum() < len(scans.handle_high)  # both ways up occur
    assert (oracle_side(scans.points, (scans.part == TIP).astype(float)) == scans.handle_high).all()
    z = scans.points[..., 2]
    assert np.allclose(z.min(axis=1), 0.0) and (z.max(axis=1) > 0.06).all()  # long axis along z, from 0
    assert np.einsum("bnk,bnk->bn", scans.normals, scans.normals) == pytest.approx(1.0, abs=1e-5)


def test_a_policy_learns_the_side_from_an_oracle_semantic_field(scans) -> None:
    oracle = np.stack([scans.part != TIP, scans.part == TIP], axis=-1).astype(np.float32)
    x = policy_inputs(scans, oracle)
    assert x.shape[-1] == 3 + 1 + 2 and (x[..., 3] == 0).all()  # xyz, the zero contact field, body/tip
    train, test = np.arange(0, 48, 2), np.arange(1, 48, 2)
    model, losses = train_policy(
        x[train], scans.handle_high[train], PolicyConfig(epochs=40, batch=8), np.random.default_rng(0), seed=0
    )
    assert losses[-1] < losses[0]
    acc = ((decide(model, x[test]) > 0) == scans.handle_high[test]).mean()
    assert acc >= 0.9
