"""physics.plausibility: a jammed episode is caught for its reasons, a held one is not, the grip limit sits at its
analytic boundary mu (2 P - |F_n|), and a short transient is not a jam."""

from __future__ import annotations

import numpy as np
import pytest

from physics.pads import PadModel
from physics.plausibility import LIMITS, Limits, assess, grip_utilization, longest_run

# the pads of the default run's sim episode 18 (a crayon): preload 4.77 N per pad
PAD = PadModel.from_overall(stiffness=1487.0, damping=2.09, normal_ratio=4.02, preload=4.77, half_gap=0.0041)
HZ = 30.0


def _held(delta: np.ndarray, pad: PadModel = PAD) -> np.ndarray:
    """The grasp wrench of a grip that sticks: K delta + D delta_dot with delta_dot the rate of delta."""
    delta_dot = np.gradient(delta, axis=0) * HZ
    return delta @ pad.stiffness().T + delta_dot @ pad.damping_matrix().T


def _stroke(frames: int = 120) -> np.ndarray:
    """A crayon's stroke in the hand: the tool pushed up its axis (G's z) and tilted, up to 1.5 mm and 0.3 rad."""
    s = np.sin(np.linspace(0.0, np.pi, frames)) ** 2
    delta = np.zeros((frames, 6))
    delta[:, 2], delta[:, 0], delta[:, 4] = 1.5e-3 * s, -0.03e-3 * s, 0.3 * s
    return delta


def test_a_held_stroke_is_plausible() -> None:
    delta = _stroke()
    v = assess(_held(delta), delta, PAD)
    assert not v.implausible and v.reasons == () and v.code == 0
    assert 0.0 < v.grip_utilization < 0.5  # ~2.2 N along the pads against a 9.5 N grip, as the default run's crayons
    assert v.disagreement < 0.05 * 2 * PAD.preload


def test_a_jammed_tool_is_caught_for_both_reasons() -> None:
    """Episode 18's lift: a constant 23.5 N grasp wrench across the pads for 29 frames while the pads' load ramps."""
    delta = _stroke(144)
    jam = slice(115, 144)
    wrench = _held(delta)
    ramp = np.linspace(0.0, 1.0, 29)[:, None]
    delta[jam] = ramp * np.array([0.08e-3, -1.07e-3, -0.52e-3, 0.52, 0.77, -0.15])  # slowly, what the pads feel
    wrench[jam] = np.array([-0.49, -23.54, -2.56, 0.02, 0.03, -0.01])
    v = assess(wrench, delta, PAD)
    assert v.implausible and v.reasons == ("grip_limit", "pad_disagreement") and v.code == 0b11
    assert v.grip_utilization == np.inf and v.grip_frames == 29  # 23.5 N > 2 P = 9.5 N: a pad would pull
    assert v.disagreement > 10.0 and v.disagreement_frames == 29


def test_the_grip_limit_is_mu_times_the_unloaded_pads_normal_load() -> None:
    """In-plane force F_t with a normal load F_n: held up to mu (2 P - |F_n|), then not; the pads agree throughout."""
    mu, p, f_n = 1.0, PAD.preload, 3.0
    limit = mu * (2 * p - f_n)
    k_inv = np.linalg.inv(PAD.stiffness())
    for scale, caught in ((1 - 1e-6, False), (1 + 1e-6, True)):
        wrench = np.tile([limit * scale * 0.6, -f_n, limit * scale * 0.8, 0.0, 0.0, 0.0], (LIMITS.min_frames, 1))
        delta = wrench @ k_inv.T  # at rest: the grasp wrench is the pads' load
        v = assess(wrench, delta, PAD, Limits(grip_friction=mu))
        assert v.grip_utilization == pytest.approx(scale, rel=1e-9)
        assert v.reasons == (("grip_limit",) if caught else ())
    # a pure normal load: nothing in-plane is asked, until one pad would have to pull
    pure = np.array([[0.0, 2 * p * (1 - 1e-6), 0, 0, 0, 0], [0.0, -2 * p * (1 + 1e-6), 0, 0, 0, 0]])
    assert list(grip_utilization(pure, p, mu)) == [0.0, np.inf]
    # twice the friction, twice the in-plane load held
    assert grip_utilization(np.array([[3.0, 0, 0, 0, 0, 0]]), p, 2.0)[0] == pytest.approx(3.0 / (2.0 * 2 * p))


def test_a_transient_shorter_than_min_frames_is_not_a_jam() -> None:
    """A crayon released from the table snaps back in the pads for a frame or two (the bench run's episode 34)."""
    delta = _stroke()
    wrench = _held(delta)
    wrench[60 : 60 + LIMITS.min_frames - 1, 1] += 12.0  # past 2 P and far from the pads' load, briefly
    short = assess(wrench, delta, PAD)
    assert short.reasons == () and short.grip_utilization == np.inf
    wrench[60 : 60 + LIMITS.min_frames, 1] += 12.0
    assert assess(wrench, delta, PAD).reasons == ("grip_limit", "pad_disagreement")


def test_a_sustained_viscous_disagreement_alone_is_caught() -> None:
    delta = _stroke()
    wrench = _held(delta)
    tol = LIMITS.disagreement_tolerance * 2 * PAD.preload
    wrench[40:50, 2] += 1.5 * tol  # along the pads, well inside the grip's capacity
    v = assess(wrench, delta, PAD)
    assert v.reasons == ("pad_disagreement",) and v.code == 0b10 and v.disagreement_frames == 10
    assert v.grip_utilization < 1.0


def test_longest_run() -> None:
    assert longest_run(np.array([], dtype=bool)) == 0
    assert longest_run(np.array([0, 1, 1, 0, 1, 1, 1, 0, 1], dtype=bool)) == 3
    assert longest_run(np.ones(5, dtype=bool)) == 5


def test_bad_inputs_are_named() -> None:
    with pytest.raises(ValueError, match=r"expected wrench and delta of shape \(T, 6\)"):
        assess(np.zeros((3, 6)), np.zeros((3, 3)), PAD)
    with pytest.raises(ValueError, match="preload > 0"):
        assess(np.zeros((3, 6)), np.zeros((3, 6)), PadModel(1.0, 1.0, 0.0, 0.0, 0.005))
    with pytest.raises(ValueError, match="min_frames: expected >= 1, found 0"):
        Limits(min_frames=0)


def test_a_world_redraws_a_jammed_trial_and_leaves_out_one_no_redraw_saves(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world's simulator jams episode 1 once (its redraw holds) and episode 2 every time: 1 is recorded from its
    redraw, 2 is left out with its reasons, 0 is untouched."""
    from types import SimpleNamespace

    from physics.world import RETRIES, WorldServices, _simulate_plausible

    held = _stroke(144)
    jammed_wrench = _held(held)
    jammed_wrench[115:] = [-0.49, -23.54, -2.56, 0.02, 0.03, -0.01]
    calls: list[tuple[int, float]] = []

    def simulate(item: tuple[int, float], cfg: object) -> SimpleNamespace:
        tool, spec = item
        calls.append((tool, spec))
        jam = tool == 2 or (tool == 1 and spec == 0.5)  # spec 0.5: the first draw; a redraw draws another
        return SimpleNamespace(wrench=jammed_wrench if jam else _held(held), delta=held, pad=PAD, spec=spec)

    run = WorldServices(
        map=lambda fn, items, label, **kw: [fn(x, **kw) for x in items],
        rng=lambda stream, i: np.random.default_rng([len(stream), i]),
        simulate=simulate,
    )
    draws = iter(np.linspace(0.1, 0.4, 2 * RETRIES))
    monkeypatch.setattr("physics.world._draw", lambda tool, h, hover, rng, cfg: float(next(draws)))
    plan, records, left_out, redrawn = _simulate_plausible(
        [(0, 0.5), (1, 0.5), (2, 0.5)], [0.0] * 3, [0.0] * 3, [0, 1, 2], None, run
    )
    assert [i for i, _ in plan] == [0, 1] and len(records) == 2
    assert plan[1][1] != 0.5 and records[1].spec == plan[1][1]  # episode 1 as redrawn
    assert left_out == {2: ["grip_limit", "pad_disagreement"]} and redrawn == {1: 1}
    assert len(calls) == 3 + 1 + RETRIES  # the plan, one redraw of 1, every redraw of 2
