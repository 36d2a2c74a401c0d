"""bench/policy_fields.py's raw side is the rollout's own network call: the bare forward on the tensors `prepared`
builds gives the contact field the rollout's per-step call (step_view with a ModelField, then cloud) puts in the
scfields cloud, from the same draws. A contract, not a timing: the ratio compares like with like only if this holds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.policy_fields import bare_forward, prepared, write_model
from learning.policy.agent import StepInputs, step_view
from learning.policy.features import CHANNELS, POLICY_VARIANTS, cloud
from schemas.params import TrainParams
from stages.train_policy import field_for


def _step(rng: np.random.Generator, n_tool: int) -> StepInputs:
    """A live step: a blade-like scan 1 cm over the measured table, a 12-frame marker stream, the newest frame."""
    scan = np.c_[rng.uniform(-0.03, 0.03, (n_tool, 2)), rng.uniform(0.0, 0.01, n_tool)]
    pose = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    markers = rng.normal(size=(12, 2, 63, 3)) * 1e-4
    return StepInputs(scan, np.eye(3)[rng.integers(3, size=n_tool)], pose, pose, pose, markers, 11, 0.04, 0.006)


def test_the_bare_forward_on_the_prepared_tensors_is_the_rollouts_contact_field(tmp_path: Path) -> None:
    write_model(tmp_path / "aligned")
    ours, raw = (field_for(tmp_path / "aligned", np.random.default_rng(3), TrainParams()) for _ in range(2))
    n_tool = ours.model.net.n_tool
    s = _step(np.random.default_rng(0), n_tool)
    variant = POLICY_VARIANTS["scfields"]
    c = cloud(variant, step_view(variant, s, ours))
    prob, force = bare_forward(raw.model.network, prepared(raw, s))
    lo = 6  # xyz and kind lead the cloud; force then prob follow (the scfields layout)
    assert variant.channels[:2] == ("force", "prob") and lo == 3 + CHANNELS["kind"]
    np.testing.assert_array_equal(c[:n_tool, lo : lo + 3], force[0, :n_tool].numpy())
    np.testing.assert_array_equal(c[:n_tool, lo + 3], prob[0, :n_tool].numpy())
    assert np.ptp(c[:n_tool, lo + 3]) > 0  # a field, not a constant the comparison would pass on anyway
    assert ours.rng.random() == raw.rng.random()  # the same draws: prepared composes what predict composes
