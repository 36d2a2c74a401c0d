"""The peeling policy: its cloud holds the rig's scan of the carrot (not a table patch), oracle-cf's truth on a
carrot, the demo steps and a live step carry the carrot's scan, the measured carrot fitted to the scan, and a tiny
peeling policy that trains and rolls out deterministically for a seed."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import torch

from learning.policy.agent import ModelField, PolicyAgent, StepInputs, step_view
from learning.policy.diffusion import DiffusionConfig, train_policy
from learning.policy.features import POLICY_VARIANTS, cloud
from learning.policy.rollout import live_inputs
from physics.calibration import MarkerCalibration
from physics.labels import contact_probability
from physics.policy_env import peel
from physics.policy_env.scrape import Observation, Privileged
from physics.policy_env.sensing import RigView
from physics.scene import SceneConfig
from schemas.base import config_from
from schemas.params.labels import LabelProbParams
from schemas.params.policy import PolicyParams
from stages.train_policy import POLICY_TASKS, demo_steps, net_config, scan_parts, training_windows
from tests.physics.test_scene import make_tool

CFG = SceneConfig(solver_iterations=10)
VIEW = RigView(table_height_error=0.002, tool_point_noise=5e-4)
SHORT = dataclasses.replace(peel.PeelConfig(), steps=24)  # the descent onto the carrot: seconds of physics
LP = LabelProbParams()
TINY_NET = {"encoder_dims": [16], "feature_dim": 16, "down_dims": [16, 32], "step_embed": 16}  # the stage tests'

N_CARROT = peel.SCAN_RINGS * peel.SCAN_AROUND


def _trial(seed: int, table_z: float) -> tuple[Any, peel.PeelTrial]:
    tool = make_tool("peeler", "mid")
    return tool, peel.draw_trial(tool, 0, table_z, np.random.default_rng(seed), CFG, SHORT, VIEW, tool.points)


def _inputs(tool: Any, trial: peel.PeelTrial, oracle: bool = False) -> Any:
    oracle_k = (LP.k, LP.half_gap) if oracle else None
    return live_inputs(trial, scan_parts(tool.part, "peeler"), tool.grasp_half_gap, MarkerCalibration(1.0), oracle_k)


def test_peel_is_a_policy_task_with_the_peelers_parts() -> None:
    assert POLICY_TASKS["peel"] == "peeler"
    parts = scan_parts(make_tool("peeler", "mid").part, "peeler")
    assert parts.shape[1] == 3 and np.all(parts[:, 2] == 0) and np.all(parts.sum(axis=1) == 1)  # handle, blade


def test_the_peeling_cloud_holds_the_carrots_scan_not_a_table_patch() -> None:
    tool, trial = _trial(0, 0.05)
    pose = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0])
    s = StepInputs(
        trial.scan_points,
        scan_parts(tool.part, "peeler"),
        pose,
        pose,
        pose,
        np.zeros((1, 2, 63, 3)),
        0,
        trial.table_observed,
        tool.grasp_half_gap,
        carrot_points=trial.carrot_points,
    )
    for name in ("vision-only", "oracle-cf"):
        var = POLICY_VARIANTS[name]
        s_var = dataclasses.replace(s, truth=(np.zeros(len(trial.scan_points)), np.zeros((len(trial.scan_points), 3))))
        c = cloud(var, step_view(var, s_var, None))
        surface = c[c[:, 4] == 1.0, :3]  # the second kind: the surface the tool works on
        assert len(surface) == N_CARROT  # the whole scan, the same count for every variant and step
        np.testing.assert_array_equal(surface, trial.carrot_points.astype(np.float64))
        # on the carrot's true surface within the scan's noise, none on the table plane
        dist = peel.carrot_sdf(trial.carrot).signed_distance(surface)
        assert np.abs(dist).max() < 6 * VIEW.tool_point_noise
        assert surface[:, 2].min() > trial.table_z + 0.5 * trial.carrot.radius * trial.carrot.taper
    # no carrot (scraping, drawing): the table patch as before
    flat = cloud(
        POLICY_VARIANTS["vision-only"],
        step_view(POLICY_VARIANTS["vision-only"], dataclasses.replace(s, carrot_points=None), None),
    )
    assert np.all(flat[flat[:, 4] == 1.0, 2] == trial.table_observed)


def test_oracle_contact_on_a_carrot_is_the_carrots_surface() -> None:
    _, trial = _trial(1, 0.05)
    c = trial.carrot
    s = np.array([0.02, 0.06, 0.1])
    on = np.column_stack([c.start + s[:, None] * c.axis, c.top(s)])
    points = np.concatenate([on, on + [0.0, 0.0, 0.02]])  # on the top line, and 2 cm above it
    identity = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    force = np.array([0.1, 0.2, 1.5])
    prob, f = peel.oracle_contact(points, identity, peel.carrot_sdf(c), force, LP.k, LP.half_gap)
    assert np.all(prob[:3] > 0.99) and np.all(prob[3:] < 0.01)  # the labels: 0.5 at half_gap, ~0 at 2 cm
    np.testing.assert_allclose(f.sum(axis=0), force)  # the carrot's force, shared among the touching points
    np.testing.assert_array_equal(
        prob, contact_probability(peel.carrot_sdf(c).signed_distance(points), LP.k, LP.half_gap)
    )


def test_the_carrot_fitted_to_the_rigs_scan_is_the_carrot() -> None:
    for seed in range(3):
        _, trial = _trial(seed, 0.05)
        c, fit = trial.carrot, peel.Carrot.from_scan(trial.carrot_points, trial.table_observed)
        assert abs(fit.radius - c.radius) < 0.5 * abs(trial.table_observed - trial.table_z) + 1.5e-3
        assert float(fit.axis @ c.axis) > np.cos(0.02) and abs(fit.length - c.length) < 5e-3
        np.testing.assert_allclose(fit.start, c.start, atol=3e-3)
        np.testing.assert_allclose(peel.Carrot.from_params(c.params(), c.table_z).vertices(), c.vertices())
    # the contact-field model's environment: the measured table and the fitted carrot, kept for the trial's scan
    field = ModelField(None, np.random.default_rng(0), 16, 0.1)  # type: ignore[arg-type]
    v, f = field.mesh(trial.table_observed, trial.carrot_points)
    assert field.mesh(trial.table_observed, trial.carrot_points)[0] is v and f.max() < len(v)
    assert v[:, 2].max() == pytest.approx(trial.table_observed + 2 * fit.radius, abs=1e-9)
    assert field.mesh(trial.table_observed)[0][:, 2].max() == pytest.approx(trial.table_observed)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, list[tuple[Any, peel.PeelTrial]]]:
    """Two short expert peels written as task_demos.zarr writes them."""
    from pipeline.store import open_artifact
    from pipeline.store.writing import ArtifactWriter
    from schemas.policy import TASK_DEMOS
    from stages.demos import write_task_demos

    items = [_trial(2, 0.05), _trial(3, 0.1)]
    plan = [(tool, trial, tool.part) for tool, trial in items]
    outcomes = [peel.run_trial(tool, trial, CFG, SHORT, VIEW) for tool, trial in items]
    path = tmp_path_factory.mktemp("peel") / "task_demos.zarr"
    w = ArtifactWriter(path, TASK_DEMOS)
    write_task_demos(w, [("peel", plan, outcomes)], "test", CFG, PolicyParams(tasks=("scrape", "peel")))
    w.finalize({})
    return open_artifact(path, TASK_DEMOS), items


def test_demo_steps_carry_the_carrot_scan_and_a_live_step_reads_the_trials(demos) -> None:
    art, items = demos
    steps = demo_steps(art, MarkerCalibration(1.0), LP, range(0, 2), "peeler")
    per_demo = np.diff(np.concatenate([art.numpy("step_start")[:1], art.numpy("step_stop")]))
    assert len(steps) == per_demo.sum()
    for e, (_, trial) in enumerate(items):
        mine = steps[int(art.numpy("step_start")[e]) : int(art.numpy("step_stop")[e])]
        for s in mine:
            np.testing.assert_array_equal(s.carrot_points, trial.carrot_points.astype(np.float32).astype(np.float64))
        assert s.truth is not None and s.truth[0].shape == (len(trial.scan_points),)
    # the demo touched the carrot: the oracle's truth says so at the last steps, 0 before the descent
    assert steps[-1].truth[0].max() > 0.5 and steps[0].truth[0].max() < 0.5
    # the live step of a trial: its scan of the carrot, and the oracle's truth from the carrot's body and force
    tool, trial = items[1]  # the carrot's top 3 cm below the start
    seen: list[StepInputs] = []
    inputs = _inputs(tool, trial, oracle=True)

    def watch(obs: Observation, priv: Privileged) -> np.ndarray:
        seen.append(inputs(obs, priv))
        return np.array([0.0, 0.0, -0.003, 0.0, 0.0, 0.0])

    peel.run_trial(tool, trial, CFG, dataclasses.replace(SHORT, steps=12), VIEW, watch)
    for s in seen:
        np.testing.assert_array_equal(s.carrot_points, trial.carrot_points)
    assert seen[-1].truth[0].max() > 0.5 and seen[0].truth[0].max() < 0.5


def _roll(policy: Any, tool: Any, trial: peel.PeelTrial, variant: str) -> Any:
    from stages.rollout import task_record

    agent = PolicyAgent(
        policy, POLICY_VARIANTS[variant], _inputs(tool, trial, variant == "oracle-cf"), None, 4, trial.seed
    )
    return task_record("peel", "seen", trial, peel.run_trial(tool, trial, CFG, SHORT, VIEW, agent))


def test_a_tiny_peeling_policy_trains_and_rolls_out_deterministically(demos) -> None:
    art, items = demos
    p = PolicyParams(tasks=("scrape", "peel"), network=TINY_NET, diffusion={"steps": 3, "batch": 8, "warmup_steps": 1})
    var = POLICY_VARIANTS["oracle-cf"]
    data = training_windows(art, MarkerCalibration(1.0), var, None, p, LP, range(0, 2), "peeler")
    assert data.points.shape[1] == len(items[0][1].scan_points) + N_CARROT + 2 * 63
    with torch.random.fork_rng():
        torch.set_num_threads(1)
        policy, _ = train_policy(net_config(p, var), config_from(DiffusionConfig, p.diffusion), data, seed=0)
    tool, trial = _trial(7, 0.0875)  # a table the demos lack
    a, b = _roll(policy, tool, trial, "oracle-cf"), _roll(policy, tool, trial, "oracle-cf")
    assert a == b and a["steps"] == SHORT.steps
