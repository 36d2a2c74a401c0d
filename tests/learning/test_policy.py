"""The diffusion policy: the normaliser round-trips, the variants differ only in their channels, the demos'
windows, a denoiser that overfits a handful of demos and whose DDIM samples reproduce them, a deterministic agent."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable

import numpy as np
import pytest
import torch

from learning.policy.agent import PolicyAgent, StepInputs, windows
from learning.policy.diffusion import DiffusionConfig, PolicyData, load_policy, save_policy, train_policy
from learning.policy.features import CHANNELS, LOW_DIM, POLICY_VARIANTS, StepView, cloud, low_dim
from learning.policy.network import PolicyNetConfig
from learning.policy.normalizer import MinMaxNormalizer
from schemas.policy import POLICY_VARIANTS as NAMES

TINY_NET = dict(encoder_dims=(32, 64), feature_dim=32, down_dims=(32, 64), step_embed=32)


def test_the_normaliser_round_trips_and_maps_to_the_unit_box() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 4)) * [1.0, 1e-3, 10.0, 0.0] + [0.0, 5.0, -2.0, 0.7]  # the last dimension constant
    n = MinMaxNormalizer.fit(x)
    y = n.normalize(x)
    assert y.min() == pytest.approx(-1.0) and y[:, :3].max() == pytest.approx(1.0) and np.all(y[:, 3] == 0.0)
    np.testing.assert_allclose(n.unnormalize(y), x, atol=1e-12)
    again = MinMaxNormalizer.from_dict(n.to_dict())
    t = torch.as_tensor(x, dtype=torch.float64)
    np.testing.assert_allclose(again.unnormalize(again.normalize(t)).numpy(), x, atol=1e-12)
    # a sampled chunk is never exactly 0 on a dimension the demos never moved: it comes back as the constant
    y_noisy = y + 0.3
    assert np.all(n.unnormalize(y_noisy)[:, 3] == 0.7)
    assert torch.all(n.unnormalize(torch.as_tensor(y_noisy))[:, 3] == 0.7)


def _view(rng: np.random.Generator) -> StepView:
    pose = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0])
    return StepView(
        rng.normal(size=(20, 3)) * 0.01,
        np.eye(3)[rng.integers(3, size=20)],
        0.02,
        pose,
        pose,
        rng.normal(size=(2, 63, 3)) * 1e-4,
        0.006,
        rng.random(20),
        rng.normal(size=(20, 3)),
    )


def test_the_variants_differ_only_in_their_channels() -> None:
    assert tuple(POLICY_VARIANTS) == NAMES
    v = _view(np.random.default_rng(1))
    clouds = {name: cloud(var, v) for name, var in POLICY_VARIANTS.items()}
    base = clouds["vision-only"]
    for name, c in clouds.items():
        var = POLICY_VARIANTS[name]
        assert c.shape == (base.shape[0], 3 + var.width)
        np.testing.assert_array_equal(c[:, :6], base[:, :6])  # the same points, the same kinds, in the same order
        assert "parts" in var.channels  # every variant sees the semantic field
    # the contact-field variants share one layout (force, prob, parts); no-force drops exactly the force
    np.testing.assert_array_equal(clouds["scfields"][:, 9:], clouds["no-force"][:, 6:])
    assert clouds["scfields"].shape[1] - clouds["no-force"].shape[1] == CHANNELS["force"]
    assert {POLICY_VARIANTS[n].channels for n in ("scfields", "sim-only-cf", "real-only-cf", "oracle-cf")} == {
        ("force", "prob", "parts")
    }
    assert {POLICY_VARIANTS[n].field for n in ("scfields", "sim-only-cf", "real-only-cf", "oracle-cf")} == {
        "aligned",
        "sim-only",
        "real-only",
        "oracle",
    }
    # raw-tactile: the marker field at the markers, nothing on the tool or the table
    raw = clouds["raw-tactile"][:, -3:]
    assert np.all(raw[:56] == 0) and np.allclose(raw[56:], v.markers.reshape(-1, 3))
    assert low_dim(v).shape == (LOW_DIM,)


def test_windows_repeat_the_first_observation_and_hold_after_the_end() -> None:
    clouds, lows = np.arange(5.0)[:, None, None], np.arange(5.0)[:, None]
    actions = np.arange(1.0, 6.0)[:, None]
    d = windows(clouds, lows, actions, np.array([0, 3]), np.array([3, 5]), n_obs=3, horizon=4)
    assert len(d) == 5
    _, low, act = d.batch(np.arange(5))
    np.testing.assert_array_equal(low[0, :, 0], [0, 0, 0])  # padded with the first
    np.testing.assert_array_equal(low[4, :, 0], [3, 3, 4])  # never across a demo's start
    np.testing.assert_array_equal(act[1, :, 0], [2, 3, 0, 0])  # zero deltas past the end


def _demos(n: int = 4) -> PolicyData:
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 16)
    acts = np.stack(
        [
            np.stack([np.sin(2 * np.pi * (t + k / n)), np.cos(np.pi * t * (k + 1)), t * k / 3, 0 * t, 0 * t, 0 * t], -1)
            for k in range(n)
        ]
    )
    return PolicyData(rng.normal(size=(n, 3, 24, 5)), rng.normal(size=(n, 3, 4)), acts)


def test_the_denoiser_overfits_a_handful_of_demos_and_ddim_reproduces_them(tmp_path) -> None:
    data = _demos()
    net = PolicyNetConfig(point_channels=2, low_dim=4, action_dim=6, **TINY_NET)
    cfg = DiffusionConfig(steps=300, batch=4, lr=2e-3, warmup_steps=20)
    with torch.random.fork_rng():
        torch.set_num_threads(1)
        policy, losses = train_policy(net, cfg, data, seed=0)
    assert np.mean(losses[-50:]) < 0.2 * np.mean(losses[:50])
    out = policy.sample(data.points, data.low_dim, torch.Generator().manual_seed(3))
    err = np.abs(out - data.actions)
    assert err.mean() < 0.1, err.mean()  # actions span [-1, 1]
    # each sample is its own demo's chunk, not another's (the observation decides)
    dist = np.abs(out[:, None] - data.actions[None]).mean(axis=(2, 3))
    np.testing.assert_array_equal(dist.argmin(axis=1), np.arange(len(data)))
    save_policy(policy, tmp_path / "p", {"variant": "test"})
    again, doc = load_policy(tmp_path / "p")
    np.testing.assert_array_equal(again.sample(data.points, data.low_dim, torch.Generator().manual_seed(3)), out)
    assert doc["diffusion"]["ema_power"] == 0.75 and doc["variant"] == "test"


def test_the_agent_replans_every_n_action_steps_and_is_deterministic() -> None:
    data = _demos(2)
    var = POLICY_VARIANTS["vision-only"]
    v = _view(np.random.default_rng(2))
    c, d = cloud(var, v), low_dim(v)
    train = PolicyData(
        np.repeat(c[None, None], 2, 0).repeat(3, 1), np.repeat(d[None, None], 2, 0).repeat(3, 1), data.actions
    )
    net = PolicyNetConfig(point_channels=var.width, low_dim=LOW_DIM, action_dim=6, **TINY_NET)
    policy, _ = train_policy(net, DiffusionConfig(steps=3, batch=2, warmup_steps=1), train, seed=0)
    s = StepInputs(
        v.tool_points,
        v.parts,
        np.array([0, 0, 0, 0, 0, 0, 1.0]),
        v.hand_pose,
        v.command_pose,
        v.markers[None],
        0,
        v.table_z,
        v.half_gap,
    )
    calls = []
    sample = policy.sample
    policy.sample = lambda *a: calls.append(1) or sample(*a)

    def run() -> np.ndarray:
        agent = PolicyAgent(policy, var, lambda obs, priv: s, None, n_action=4, seed=5)
        return np.stack([agent(None, None) for _ in range(10)])

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    assert len(calls) == 6  # steps 0, 4 and 8 of each run
    assert dataclasses.asdict(policy.cfg)["inference_steps"] == 10


def test_paired_statistics_are_exact_mcnemar_and_wilson() -> None:
    from learning.policy.rollout import table
    from physics.stats import mcnemar_exact

    a = np.array([1, 1, 1, 1, 1, 1, 0, 0], dtype=bool)
    b = np.array([0, 0, 0, 0, 0, 1, 0, 0], dtype=bool)
    assert mcnemar_exact(a, b) == pytest.approx(2 * 0.5**5)  # five discordant pairs, all one way
    assert mcnemar_exact(a, a) == 1.0
    rows = {
        "scfields": [{"split": "seen", "success": bool(x), "eff": 0.5, "eff_norm": 0.6} for x in a],
        "vision-only": [{"split": "seen", "success": bool(x), "eff": 0.1, "eff_norm": 0.2} for x in b],
    }
    t = table(rows, "scfields", ("seen", "unseen"))
    assert t["scfields"]["seen"]["sr"] == 0.75 and t["vision-only"]["all"]["p_vs_scfields"] == pytest.approx(0.0625)
    assert t["scfields"]["unseen"]["trials"] == 0
    lo, hi = t["scfields"]["seen"]["sr_lo"], t["scfields"]["seen"]["sr_hi"]
    assert lo == pytest.approx(0.409, abs=1e-3) and hi == pytest.approx(0.929, abs=1e-3)  # Wilson, 6 of 8


def _moving_inputs(v: StepView) -> Callable[[int, None], StepInputs]:
    """Step k's rig view: the tool 2 mm lower and 1 mm further along each step, its marker stream k + 1 frames."""

    def inputs(k: int, _: None) -> StepInputs:
        pose = np.array([0.0, 0.001 * k, 0.1 - 0.002 * k, 0.0, 0.0, 0.0, 1.0])
        return StepInputs(v.tool_points, v.parts, pose, v.hand_pose, v.command_pose,
                          np.repeat(v.markers[None], k + 1, 0) * (k + 1), k, v.table_z, v.half_gap)  # fmt: skip

    return inputs


def _field(points: np.ndarray, markers: np.ndarray, frame: int, *_: object) -> tuple[np.ndarray, np.ndarray]:
    """A stand-in contact field that changes with the step: contact below 9 cm, a force growing with the frame."""
    prob = 1.0 / (1.0 + np.exp((points[:, 2] - 0.09) * 500.0))
    return prob, np.outer(prob, [0.1, -0.2, 1.0]) * (frame + 1) * 0.37


def test_the_agent_records_the_cloud_it_fed_the_policy_at_the_fixed_steps_without_changing_an_action() -> None:
    from learning.policy.agent import step_view
    from learning.policy.frames import FRAME_UNITS, field_frames, frame_arrays, frame_steps

    var = POLICY_VARIANTS["scfields"]
    v = _view(np.random.default_rng(4))
    inputs = _moving_inputs(v)
    c0, d0 = cloud(var, step_view(var, inputs(0, None), _field)), low_dim(v)
    train = PolicyData(np.repeat(c0[None, None], 2, 0).repeat(3, 1), np.repeat(d0[None, None], 2, 0).repeat(3, 1),
                       _demos(2).actions)  # fmt: skip
    net = PolicyNetConfig(point_channels=var.width, low_dim=LOW_DIM, action_dim=6, **TINY_NET)
    policy, _ = train_policy(net, DiffusionConfig(steps=3, batch=2, warmup_steps=1), train, seed=0)
    fed: list[np.ndarray] = []
    sample = policy.sample
    policy.sample = lambda clouds, *a: fed.append(clouds[0, -1].copy()) or sample(clouds, *a)
    steps = frame_steps(12)
    assert steps == (3, 6, 9)  # a quarter, a half and three quarters of the steps, whatever the trial shows

    def run(record: tuple[int, ...]) -> tuple[np.ndarray, PolicyAgent]:
        agent = PolicyAgent(policy, var, inputs, _field, n_action=1, seed=5, record=record)
        return np.stack([agent(k, None) for k in range(12)]), agent

    bare, _ = run(())
    fed.clear()
    acts, agent = run(steps)
    np.testing.assert_array_equal(acts, bare)  # recording changes no action
    assert sorted(agent.frames) == list(steps)
    for k in steps:
        direct = cloud(var, step_view(var, inputs(k, None), _field))
        np.testing.assert_array_equal(agent.frames[k], fed[k])  # the newest cloud of step k's sample
        np.testing.assert_array_equal(agent.frames[k], direct)
    times = np.arange(12) * 0.1 + 1 / 30
    rows = json.loads(json.dumps(field_frames(var, agent.frames, times)))  # as trials.json holds them
    assert [r["step"] for r in rows] == list(steps) and [r["t"] for r in rows] == [0.3333, 0.6333, 0.9333]
    tool = len(v.tool_points)
    for r in rows:
        c, got = agent.frames[r["step"]], frame_arrays(r)
        assert got["kind"] == [tool, 36, 126] and got["xyz"].shape == (len(c), 3)
        # each channel within half its step of the cloud's value
        assert np.abs(got["xyz"] - c[:, :3]).max() <= FRAME_UNITS["xyz_10um"] / 2 + 1e-12
        assert np.abs(got["prob"] - c[:tool, 9]).max() <= FRAME_UNITS["prob_permille"] / 2 + 1e-12
        force = np.linalg.norm(c[:tool, 6:9], axis=1)
        assert np.abs(got["force"] - force).max() <= FRAME_UNITS["force_mN"] / 2 + 1e-12
        assert np.all(c[tool:, 6:10] == 0)  # the field lives on the tool's points: nothing else to record
    early, late = (frame_arrays(r) for r in (rows[0], rows[-1]))
    assert late["force"].max() > early["force"].max() > 0  # the frames differ: each is its own step's
    # a variant without a field records its points only; one without force its probability only
    for name, keys in (("vision-only", set()), ("no-force", {"prob_permille"})):
        other = POLICY_VARIANTS[name]
        row = field_frames(other, {3: cloud(other, step_view(other, inputs(3, None), _field))}, times)[0]
        assert set(row) - {"step", "t", "kind", "xyz_10um"} == keys
