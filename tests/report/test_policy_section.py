"""The report's policy chapter (report/policy.py): Tables III–V from a small rollout's metrics.json with known
numbers, "not run" for a task the config did not run, and the rollout figure from trials.json's traces."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import plotly.io as pio
import pytest

from learning.policy.features import POLICY_VARIANTS, StepView, cloud
from learning.policy.frames import field_frame, frame_arrays
from report import policy as P
from report.figures import rollout_figure


def _split(sr: float, n: int, lo: float, hi: float, eff: float, norm: float, **p: float) -> dict[str, Any]:
    return {"trials": n, "sr": sr, "sr_lo": lo, "sr_hi": hi, "eff": eff, "eff_norm": norm, **p}


def _trace(z0: float, force: float) -> dict[str, list[Any]]:
    return {"t": [0.0, 0.1, 0.2], "path": [[0.0, 0.0, z0], [0.0, 0.01, z0 - 0.01], [0.0, 0.02, z0 - 0.01]],
            "force": [0.0, force, force]}  # fmt: skip


def _record(split: str, success: bool, z0: float = 0.11, force: float = 1.0) -> dict[str, Any]:
    return {"split": split, "tool": 0 if split == "seen" else 4, "table_z": 0.0375, "success": success,
            "trace": _trace(z0, force)}  # fmt: skip


def _frames(variant: str, seed: int) -> list[dict[str, Any]]:
    """Steps 1, 2 of a trial as the rollout records them (the project's encoder on a cloud of 12 tool points): the
    tool 1 cm lower at step 2, its lowest points in contact with a force of up to 2 N."""
    rng = np.random.default_rng(seed)
    pts, parts = rng.uniform(-0.01, 0.01, (12, 3)), np.eye(3)[rng.integers(3, size=12)]
    pose = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    out = []
    for step in (1, 2):
        tool = pts + [0.0, 0.01 * step, 0.06 - 0.01 * step]
        prob = (tool[:, 2] < 0.045).astype(float)
        view = StepView(tool, parts, 0.04, pose, pose, np.zeros((2, 63, 3)), 0.006, prob, np.outer(prob, [0, 0, 2.0]))
        out.append(field_frame(POLICY_VARIANTS[variant], step, 0.1 * step, cloud(POLICY_VARIANTS[variant], view)))
    return out


#: scraping by scfields, vision-only, the expert and blind on 2 + 2 paired trials (the rollout's shape); the two
#: trained policies' trial 2 with its recorded clouds
METRICS = {
    "scrape": {
        "blind": {
            "seen": _split(0.5, 2, 0.0945, 0.9055, 0.25, 0.3, p_vs_scfields=1.0),
            "unseen": _split(0.0, 2, 0.0, 0.6576, 0.0, 0.0, p_vs_scfields=0.5),
            "all": _split(0.25, 4, 0.0456, 0.6994, 0.125, 0.15, p_vs_scfields=0.25),
        },
        "expert": {
            "seen": _split(1.0, 2, 0.3424, 1.0, 0.8, 0.9, p_vs_scfields=1.0),
            "unseen": _split(1.0, 2, 0.3424, 1.0, 0.6, 0.7, p_vs_scfields=1.0),
            "all": _split(1.0, 4, 0.5101, 1.0, 0.7, 0.8, p_vs_scfields=1.0),
        },
        "vision-only": {
            "seen": _split(1.0, 2, 0.3424, 1.0, 0.8, 0.9, p_vs_scfields=1.0),
            "unseen": _split(0.5, 2, 0.0945, 0.9055, 0.3, 0.35, p_vs_scfields=1.0),
            "all": _split(0.75, 4, 0.3006, 0.9544, 0.55, 0.625, p_vs_scfields=1.0),
        },
        "scfields": {
            "seen": _split(1.0, 2, 0.3424, 1.0, 0.8, 0.9),
            "unseen": _split(1.0, 2, 0.3424, 1.0, 0.6, 0.7),
            "all": _split(1.0, 4, 0.5101, 1.0, 0.7, 0.8),
        },
    }
}
TRIALS: dict[str, dict[str, list[dict[str, Any]]]] = {
    "scrape": {
        "scfields": [_record("seen", True), _record("seen", True), _record("unseen", True), _record("unseen", True)],
        "vision-only": [
            _record("seen", True),
            _record("seen", True),
            _record("unseen", False, force=0.0),
            _record("unseen", True),
        ],
        "expert": [_record("seen", True)] * 4,
        "blind": [_record("seen", True), _record("seen", False), _record("unseen", False), _record("unseen", False)],
    }
}
TRIALS["scrape"]["scfields"][2] = TRIALS["scrape"]["scfields"][2] | {"frames": _frames("scfields", 0)}
TRIALS["scrape"]["vision-only"][2] = TRIALS["scrape"]["vision-only"][2] | {"frames": _frames("vision-only", 0)}
DEMOS = {"scrape": {"trials": 12, "sr": 1.0, "sr_lo": 0.7575, "sr_hi": 1.0, "slipped": 0}}


def write_policy_fixture(root: Path) -> None:
    """The rollout's and demos' JSON of this module's small run under `root`'s artifacts/policy (the report stage's
    policy inputs, for a pipeline test that runs no policy stage)."""
    d = root / "artifacts/policy"
    d.mkdir(parents=True, exist_ok=True)
    for name, doc in (("metrics", METRICS), ("trials", TRIALS), ("demos", DEMOS)):
        (d / f"{name}.json").write_text(json.dumps(doc))


def _rows(lines: list[str]) -> dict[str, list[str]]:
    return {c[0]: c[1:] for c in ([x.strip() for x in line.strip("|").split("|")] for line in lines[2:])}


def test_table_iii_shows_the_known_numbers_in_the_papers_shape() -> None:
    lines = P.task_table("scrape", METRICS["scrape"])
    assert lines[0] == (
        "| policy | SR seen | SR unseen | Eff seen | Eff unseen | Eff Norm seen | Eff Norm unseen "
        "| McNemar p vs scfields (seen · unseen · all) |"
    )
    rows = _rows(lines)
    assert list(rows) == ["scfields", "vision-only", "expert", "blind"]  # scfields first, the references last
    assert rows["vision-only"] == ["2 / 2 (0.34–1.00)", "1 / 2 (0.09–0.91)", "0.80", "0.30", "0.90", "0.35",
                                   "1 · 1 · 1"]  # fmt: skip
    assert rows["blind"][-1] == "1 · 0.5 · 0.25"
    assert rows["scfields"][-1] == "— · — · —"  # the reference has no p against itself


def test_a_task_the_config_did_not_run_says_not_run_and_one_it_ran_has_its_table() -> None:
    sections = dict(P.policy_sections(METRICS, TRIALS, DEMOS))
    for heading in ("Table IV: crayon drawing", "Table V: peeling"):
        assert sections[heading].startswith("<p>not run:")
    scrape = sections["Table III: scraping"]
    assert "<td>vision-only</td>" in scrape and "1 / 2 (0.09–0.91)" in scrape
    assert "12 / 12 (Wilson 95 % 0.76–1.00) succeeded" in scrape  # the demos' expert line
    assert "2 on seen tools, 2 on unseen ones" in scrape
    assert not any(h.startswith("A crayon") or h.startswith("A peeling") for h in sections)


def test_draw_and_peel_tables_read_rates_and_bootstrap_means() -> None:
    rate = {"rate": 0.5, "lo": 0.0945, "hi": 0.9055}
    split = {"trials": 2, "success": rate, "snap": {"rate": 0.0, "lo": 0.0, "hi": 0.6576},
             "consistency": {"mean": 0.95, "lo": 0.9, "hi": 1.0}, "contact": rate, "cut_in": rate,
             "peel_length": {"mean": 0.0612, "lo": 0.06, "hi": 0.0625}, "slipped": 0}  # fmt: skip
    metrics = {"expert": {s: split for s in ("seen", "unseen", "all")},
               "blind": {s: split | {"p_vs_expert": 0.5} for s in ("seen", "unseen", "all")}}  # fmt: skip
    draw = _rows(P.task_table("draw", metrics))
    assert list(draw) == ["expert", "blind"]
    assert draw["blind"] == ["0.95 (0.90–1.00)"] * 2 + ["0 / 2 (0.00–0.66)"] * 2 + ["1 / 2 (0.09–0.91)"] * 2 + [
        "0.5 · 0.5 · 0.5"
    ]
    peel = P.task_table("peel", metrics)
    assert "McNemar p vs expert" in peel[0] and "6.12 cm (6.00–6.25)" in peel[3]


def test_the_figure_sets_scfields_beside_vision_only_on_the_trial_they_differ() -> None:
    assert P.pick_trial(TRIALS["scrape"], P.FIGURE_PAIR) == 2  # the unseen trial vision-only lost
    heading, body = P.rollout_section("scrape", TRIALS["scrape"])
    assert heading == "A scraping rollout: scfields beside vision-only"
    spec = body[body.index("{") : body.rindex("}") + 1]
    assert "trial 2 (unseen tool 4, table at 3.75 cm)" in spec and "vision-only: failure" in spec
    fig = rollout_figure("scrape", {p: TRIALS["scrape"][p][2]["trace"] for p in ("scfields", "vision-only")})
    assert [t.name for t in fig.data] == ["scfields", "scfields", "vision-only", "vision-only"]
    assert list(fig.data[0].y) == pytest.approx([11.0, 10.0, 10.0])  # the path's height in cm, against y
    assert list(fig.data[3].y) == [0.0, 0.0, 0.0] and list(fig.data[1].y) == [0.0, 1.0, 1.0]  # the force
    assert pio.to_json(fig) == pio.to_json(
        rollout_figure("scrape", {p: TRIALS["scrape"][p][2]["trace"] for p in ("scfields", "vision-only")})
    )
    assert "the cloud each policy was fed at fixed steps" in body


def test_the_figure_shows_each_policys_cloud_at_the_recorded_steps() -> None:
    _, body = P.rollout_section("scrape", TRIALS["scrape"])
    pair = ("scfields", "vision-only")
    frames = {p: [frame_arrays(f) for f in TRIALS["scrape"][p][2]["frames"]] for p in pair}
    fig = rollout_figure("scrape", {p: TRIALS["scrape"][p][2]["trace"] for p in pair}, frames=frames)
    assert "scfields, step 1 (0.10 s)" in body and "tool points" in body  # the section's figure has them
    titles = [a.text for a in fig.layout.annotations]
    assert titles[2:] == ["scfields, step 1 (0.10 s)", "scfields, step 2 (0.20 s)",
                          "vision-only, step 1 (0.10 s)", "vision-only, step 2 (0.20 s)"]  # fmt: skip
    # after the path and the force of each policy: per panel the surface, the pads' markers, the tool
    panels = fig.data[4:]
    assert len(panels) == 3 * 4 and [t.name for t in panels[:3]] == ["surface points", "pad markers", "tool points"]
    tool = panels[2]  # scfields at step 1, side view (y, z) in cm, ordered by contact probability
    f0 = frames["scfields"][0]
    order = np.argsort(f0["prob"], kind="stable")
    np.testing.assert_allclose(tool.y, f0["xyz"][:12][order, 2] * 100.0)
    np.testing.assert_array_equal(tool.marker.color, f0["prob"][order])
    assert tool.marker.colorscale is not None and tool.marker.showscale
    sizes = np.asarray(tool.marker.size)
    assert sizes[f0["prob"][order] == 1].min() > sizes[f0["prob"][order] == 0].max()  # force as the marker's size
    assert 0 < f0["prob"].sum() < 12 and f0["force"].max() == pytest.approx(2.0)
    surface = panels[0]
    assert len(surface.x) == 36 and np.allclose(surface.y, 4.0)  # the measured table's patch, at 4 cm
    seen = panels[8]  # vision-only at step 1: its points, no field
    assert isinstance(seen.marker.color, str) and seen.customdata is None
    np.testing.assert_allclose(seen.y, frames["vision-only"][0]["xyz"][:12, 2] * 100.0)
    assert [s.x0 for s in fig.layout.shapes] == [0.1, 0.2]  # each step's time on the force panel
    # a trials.json written before the rollout recorded clouds: the path and the force alone, and a note
    old = {p: [r | {"frames": []} for r in rows] for p, rows in TRIALS["scrape"].items()}
    _, body = P.rollout_section("scrape", old)
    assert "records no clouds" in body and "tool points" not in body


def test_without_trained_policies_the_figure_shows_the_expert_beside_blind() -> None:
    trials = {p: TRIALS["scrape"][p] for p in ("expert", "blind")}
    heading, body = P.rollout_section("scrape", trials)
    assert (
        heading == "A scraping rollout: expert beside blind"
        and "The expert beside blind: no policy was trained on it" in body
    )
    _, body = P.rollout_section("scrape", {p: TRIALS["scrape"][p] for p in ("expert", "blind", "vision-only")})
    assert "of scfields, vision-only it ran vision-only" in body
    with pytest.raises(ValueError, match="task: expected one of"):
        rollout_figure("mop", {})
