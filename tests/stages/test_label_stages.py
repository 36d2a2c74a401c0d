"""label-prob and label-force on a hand-made dynamics artifact with known geometry."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from physics.force_labels import clip_magnitudes
from physics.labels import contact_probability, depth_modulation
from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.labels import LABEL_FORCE, LABEL_PROB
from schemas.tools import TOOLS
from tests.conftest import write_params
from tests.fixtures import write_dynamics

HEIGHTS = [np.array([0.05, 0.004, 0.0, -0.001]), np.array([0.002, 0.02])]


@pytest.fixture
def labelled(workdir: Path, tiny_tools: Path) -> tuple[Path, np.ndarray]:
    shutil.copytree(tiny_tools, workdir / "artifacts" / "tools.zarr")
    points = open_artifact(workdir / "artifacts" / "tools.zarr", TOOLS).numpy("points")
    tools = [0, 1]
    contacts = []
    for e, hs in enumerate(HEIGHTS):
        lowest = points[tools[e]][np.argmin(points[tools[e]][:, 2])].astype(float)
        contacts.append([np.array([lowest + [0.0, 0.0, 0.02 + h]]) if h <= 0.004 else np.zeros((0, 3)) for h in hs])
    write_dynamics(workdir / "artifacts" / "sim" / "dynamics.zarr", HEIGHTS, tools, table_z=0.02, contacts=contacts)
    return workdir, points


def _expected_sdf(points: np.ndarray) -> np.ndarray:
    """Tool upright over a big table: the signed distance is the height of each point above the top."""
    return np.concatenate([points[t][None, :, 2] + hs[:, None] for t, hs in zip([0, 1], HEIGHTS, strict=True)])


def test_label_prob_matches_the_plane_sdf_and_the_closed_form(labelled: tuple[Path, np.ndarray]) -> None:
    root, points = labelled
    run_stage("label-prob")
    art = open_artifact(root / "artifacts/sim/label_prob.zarr", LABEL_PROB)
    sdf, prob = art.numpy("sdf"), art.numpy("prob")
    expected = _expected_sdf(points)
    np.testing.assert_allclose(sdf, expected, atol=2e-6)
    np.testing.assert_allclose(prob, contact_probability(expected), atol=1e-4)
    assert prob[3].max() == 1.0  # the penetrating frame
    assert prob[0].max() < 1e-6  # 5 cm above the table
    assert art.provenance["params"]["label_prob"]["k"] == 1.7
    assert set(art.provenance["inputs"]) == {"tools", "dynamics"}


def test_label_force_follows_the_single_contact(labelled: tuple[Path, np.ndarray]) -> None:
    """One 1 N contact straight up: the paper's labels S(d_i) ẑ, clipped, scaled so they add up to 1 N."""
    root, _ = labelled
    run_stage("label-prob")  # its sdf is label-force's own (the same Open3D call), stored
    run_stage("label-force")
    art = open_artifact(root / "artifacts/sim/label_force.zarr", LABEL_FORCE)
    force = art.numpy("force").astype(float)
    sdf = open_artifact(root / "artifacts/sim/label_prob.zarr", LABEL_PROB).numpy("sdf").astype(float)
    seed = clip_magnitudes(depth_modulation(sdf)[:, :, None] * np.array([0.0, 0.0, 1.0]))
    np.testing.assert_array_equal(force[[0, 5]], 0.0)  # frames with no contact
    manifold, label = art.numpy("manifold_normal_total"), art.numpy("label_normal_total")
    np.testing.assert_array_equal(manifold, [0, 1, 1, 1, 1, 0])
    np.testing.assert_allclose(label, manifold, rtol=1e-12, atol=0)  # force-conserving labels
    np.testing.assert_allclose(np.linalg.norm(force.sum(axis=1), axis=1), manifold, rtol=1e-6)  # as stored (float32)
    for f in (1, 2, 3, 4):
        on = seed[f, :, 2] > 0
        assert on.sum() >= 2
        np.testing.assert_allclose(force[f][:, :2], 0.0, atol=1e-7)  # straight up, as the contact
        np.testing.assert_array_equal(force[f][~on], 0.0)
        # the paper's spatial profile, times one scalar: 1 N over the paper's sum
        np.testing.assert_allclose(force[f][on, 2], seed[f, on, 2] / seed[f, :, 2].sum(), rtol=1e-6)
    assert seed[3, :, 2].sum() > 2.0  # the penetrating frame: the paper's labels would add up to over 2 N


def test_touch_gated_sim_labels_call_a_hovering_frame_no_contact(workdir: Path, tiny_tools: Path) -> None:
    """label_prob.touch_gate: a frame whose tool hovers within the label's gap but carries no load is no contact;
    a touching frame keeps its gap label, as the world oracle defines it."""
    shutil.copytree(tiny_tools, workdir / "artifacts" / "tools.zarr")
    points = open_artifact(workdir / "artifacts" / "tools.zarr", TOOLS).numpy("points")
    contacts = []
    for e, hs in enumerate(HEIGHTS):  # a contact only where the tool reaches the table: 4 and 2 mm are hovers
        lowest = points[e][np.argmin(points[e][:, 2])].astype(float)
        contacts.append([np.array([lowest + [0.0, 0.0, 0.02 + h]]) if h <= 0.0 else np.zeros((0, 3)) for h in hs])
    write_dynamics(workdir / "artifacts" / "sim" / "dynamics.zarr", HEIGHTS, [0, 1], table_z=0.02, contacts=contacts)
    run_stage("label-prob")
    before = open_artifact(workdir / "artifacts/sim/label_prob.zarr", LABEL_PROB)
    ungated, sdf = before.numpy("prob"), before.numpy("sdf")
    write_params(workdir / "params.yaml", {"label_prob": {"touch_gate": True}})
    run_stage("label-prob")
    art = open_artifact(workdir / "artifacts/sim/label_prob.zarr", LABEL_PROB)
    gated = art.numpy("prob")
    hovering, touching = [1, 4], [2, 3]
    assert ungated[hovering].max() > 0.5  # what the gap alone calls them
    np.testing.assert_array_equal(gated[hovering], 0.0)
    np.testing.assert_array_equal(gated[touching], ungated[touching])
    np.testing.assert_array_equal(art.numpy("sdf"), sdf)  # the distances label-force reads are the same
