"""The evaluate stage scores every drawn frame against the oracle, and the pseudo-GT only where it is valid."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from pipeline.registry import VARIANTS as VARIANT_ORDER
from stages.datasets import Source
from stages.evaluate import ROWS, Views, _clearance, _score_split, chosen_thresholds, pseudo_label_note

POINTS = 4
EPISODE = np.array([0, 0, 1, 1, 2, 2])
VALID = np.array([True, False, True, True, False, True])  # frames 1 and 4: the pseudo-labeller failed
TRUTH = np.zeros((6, POINTS))
TRUTH[:, 0] = 1.0  # the oracle: contact at point 0 in every frame
PSEUDO = TRUTH.copy()
PSEUDO[~VALID] = 0.0  # what a failed label holds: nothing to score against


def _source() -> Source:
    inputs = [
        SimpleNamespace(prob=PSEUDO[f], force=np.zeros((POINTS, 3)), tool_points=np.zeros((POINTS, 3)))
        for f in range(6)
    ]
    src = Source(
        kind="real",
        episode=EPISODE,
        offsets=np.array([0, 2, 4, 6]),
        points_tool=np.zeros((1, POINTS, 3)),
        tool=np.zeros(6, dtype=int),
        tool_pose=np.zeros((6, 7)),
        hand_pose=np.zeros((6, 7)),
        half_gap=np.zeros(3),
        markers=np.zeros((6, 2, 63, 3)),
        environments=[],
        labels=None,
        usable=VALID,
        episode_tool=np.zeros(3, dtype=int),
        episode_category=np.zeros(3, dtype=int),
    )
    src.inputs = lambda frames: [inputs[f] for f in frames]
    return src


class _Oracle:
    def array(self, name: str) -> SimpleNamespace:
        data = {"prob": TRUTH, "force": np.zeros((6, POINTS, 3))}[name]
        return SimpleNamespace(get_orthogonal_selection=lambda sel: data[sel[0]])


def _predict(name: str, inputs: list, indexed: dict) -> tuple[np.ndarray, np.ndarray]:
    prob = np.zeros((len(inputs), POINTS))
    prob[:, 0] = 1.0  # every model finds the contact in every frame
    return prob, np.zeros((len(inputs), POINTS, 3))


NEAR = np.array([True, False, True, True, False, False])  # the split's near-surface cut, as evaluate draws it


def _score(oracle: _Oracle | None) -> tuple[dict, dict, dict[str, list[np.ndarray]]]:
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ROWS}
    thresholds = {name: (None, False) for name in VARIANT_ORDER}
    frames = np.arange(6)
    scores, scores_oracle = _score_split(
        _predict, "real_crayon", 2, _source(), frames, oracle, thresholds, rows, Views(), NEAR
    )
    return scores, scores_oracle, rows


def test_every_row_carries_its_frame_s_near_surface_cut() -> None:
    _, _, rows = _score(None)
    cut = np.concatenate(rows["near_surface"])
    assert cut.dtype == np.int8 and len(cut) == 6 * len(VARIANT_ORDER)
    np.testing.assert_array_equal(
        cut.reshape(len(VARIANT_ORDER), 6), np.tile(NEAR.astype(np.int8), (len(VARIANT_ORDER), 1))
    )


def test_the_draw_candidates_include_frames_without_a_valid_label() -> None:
    src = _source()
    assert src.frames_of(np.array([0, 2])).tolist() == [0, 5]  # training: valid labels only
    assert src.frames_of(np.array([0, 2]), labelled_only=False).tolist() == [0, 1, 4, 5]


def test_the_oracle_scores_every_frame_and_the_pseudo_gt_only_the_valid_ones() -> None:
    scores, scores_oracle, rows = _score(_Oracle())
    s, so = scores["aligned"], scores_oracle["aligned"]
    assert len(so.tp) == 6 and so.tp.tolist() == [1.0] * 6  # frames 1 and 4 scored against the oracle too
    assert len(s.tp) == 4 and s.fp.sum() == 0  # the failed labels' empty truth would have made false positives
    f1 = np.concatenate(rows["f1"])[:6]
    assert np.isnan(f1[~VALID]).all() and (f1[VALID] == 1.0).all()
    assert (np.concatenate(rows["f1_oracle"])[:6] == 1.0).all()
    counts = np.concatenate(rows["counts"])[:6]  # the truth the tables use: the oracle, every frame
    assert counts.tolist() == [[1.0, 0.0, 0.0]] * 6


def test_without_an_oracle_the_rows_say_which_frames_were_not_scored() -> None:
    scores, scores_oracle, rows = _score(None)
    assert not scores_oracle and len(scores["aligned"].tp) == 4
    counts = np.concatenate(rows["counts"])[:6]
    assert np.isnan(counts[~VALID]).all() and np.isfinite(counts[VALID]).all()


def test_the_pseudo_gt_table_counts_the_frames_it_leaves_out() -> None:
    assert pseudo_label_note(6, 2, True) == (
        "Frames: 2 of the 6 frames have no valid pseudo-label and are left out of this table; "
        "the oracle's table scores all 6."
    )
    assert pseudo_label_note(6, 0, False) == "Frames: all 6 frames have a valid pseudo-label."


def test_a_real_frame_s_clearance_is_its_recorded_points_above_its_recorded_table() -> None:
    """The points in the tool frame, placed by the recorded pose (frame 0 turned 90 degrees about y, which takes
    the tool's +x down), above the table the recording gives each frame; the sim side reads label-prob's sdf."""
    src = _source()
    src.points_tool = np.array([[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.0, 0.05]]])
    s = np.sqrt(0.5)
    src.tool_pose = np.array([[0.0, 0.0, 0.03, 0.0, s, 0.0, s]] + [[0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 1.0]] * 5)
    table = np.array([0.015, 0.025, 0.0, 0.0, 0.0, 0.0])
    measured = SimpleNamespace(numpy=lambda name: {"table_z": table}[name])
    np.testing.assert_allclose(_clearance(src, np.array([0, 1]), measured, None), [0.005, -0.005], atol=1e-12)
    sim = _source()
    sim.kind = "sim"
    sdf = np.array([[0.02, 0.003], [-0.001, 0.04], [0.5, 0.6]])
    label_prob = SimpleNamespace(
        array=lambda name: SimpleNamespace(get_orthogonal_selection=lambda sel: {"sdf": sdf}[name][sel[0]])
    )
    np.testing.assert_allclose(_clearance(sim, np.array([0, 2]), None, label_prob), [0.003, 0.5])


def test_the_pseudo_labels_own_scores_against_the_oracle() -> None:
    """On the frames they label, the fixture's pseudo-labels are the oracle's contact (F1 1) with no force beside
    the oracle's none (nMSE undefined: nothing to normalise by); a pseudo-label that misses the contact in half of
    its frames scores F1 2/3."""
    from stages.evaluate import pseudo_label_scores

    src = _source()
    frames = np.flatnonzero(VALID)
    got = pseudo_label_scores("real_scraper", src, frames, _Oracle())
    assert got["real_scraper.pseudo_labels.f1_oracle"] == 1.0
    assert np.isnan(got["real_scraper.pseudo_labels.force_nmse_oracle"])
    missed = PSEUDO.copy()
    missed[[0, 2]] = 0.0  # two of the four labelled frames call nothing a contact
    src.inputs = lambda fr: [SimpleNamespace(prob=missed[f], force=np.zeros((POINTS, 3))) for f in fr]
    got = pseudo_label_scores("real_scraper", src, frames, _Oracle())
    assert got["real_scraper.pseudo_labels.f1_oracle"] == 2 * 2 / (2 * 2 + 0 + 2)


def test_a_run_s_scores_rebuild_from_its_rows_against_the_truth_the_orderings_use() -> None:
    """What `scf seeds report` judges is what evaluate judged: the oracle's scores of every frame where the world
    has one, else the pseudo-GT's of the valid frames."""
    from learning.evaluation import FrameScores
    from learning.seed_runs import split_runs
    from schemas.evaluation import SPLITS

    for oracle in (_Oracle(), None):
        scores, scores_oracle, rows = _score(oracle)
        flat = {k: np.concatenate(v) for k, v in rows.items()}
        run = split_runs(flat, list(SPLITS), list(VARIANT_ORDER))["real_crayon"]
        judged = scores_oracle if oracle else scores
        assert run.truth == ("oracle" if oracle else "labels") and set(run.scores) == set(VARIANT_ORDER)
        assert run.frame.tolist() == ([0, 1, 2, 3, 4, 5] if oracle else [0, 2, 3, 5])
        for v in VARIANT_ORDER:
            for k in FrameScores.__dataclass_fields__:
                np.testing.assert_array_equal(getattr(run.scores[v], k), getattr(judged[v], k), err_msg=f"{v} {k}")


def test_chosen_thresholds_are_each_members_last_calibrated_stages() -> None:
    summary = {
        "sim": {"chosen_threshold": 0.61},
        "real": {"chosen_threshold": 0.42},  # the real stage chose last: its threshold is the head's
        "sim@1": {"chosen_threshold": 0.58},  # member 1 had no real stage (a sim-only ensemble)
        "sim@2": {"chosen_threshold": None},
        "real@2": {"chosen_threshold": 0.39},
    }
    assert chosen_thresholds(SimpleNamespace(summary=summary, members=3)) == (0.42, 0.58, 0.39)
    assert (
        chosen_thresholds(SimpleNamespace(summary={"sim": {"from": "sim-only"}}, members=None)) == ()
    )  # a model from before the key
    assert chosen_thresholds(SimpleNamespace(summary=None, members=None)) == ()
