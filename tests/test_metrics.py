"""Segmentation metrics: hand-computed cases and a cross-check of boundary F1 against ruptures."""

import numpy as np
import pytest

from selfimitate_jax.errors import InputError
from selfimitate_jax.metrics import change_points, check_ground_truth, match_segments, score_segments


def test_perfect_segmentation():
    s = score_segments([[10, 29], [50, 79]], [10, 50], [29, 79])
    assert s.acc_start == 100.0 and s.acc_end == 100.0
    assert s.f1 == 1.0 and s.err_start == 0.0 and s.err_end == 0.0


def test_hand_computed_accuracy():
    # Action [10, 29] has L = 20: start off by 2 -> 90 %, end off by 5 -> 75 %.
    # Action [50, 79] (L = 30) is missed -> 0 % on both.
    s = score_segments([[12, 34]], [10, 50], [29, 79])
    np.testing.assert_allclose(s.per_action_acc_start, [90.0, 0.0])
    np.testing.assert_allclose(s.per_action_acc_end, [75.0, 0.0])
    assert s.acc_start == pytest.approx(45.0) and s.acc_end == pytest.approx(37.5)
    np.testing.assert_array_equal(s.matched, [0, -1])
    # Change points: true {10, 30, 50, 80}, predicted {12, 35}; only 12 is within 3 frames.
    assert s.precision == pytest.approx(0.5) and s.recall == pytest.approx(0.25)
    assert s.f1 == pytest.approx(2 * 0.5 * 0.25 / 0.75)


def test_fragmented_detection_matches_largest_overlap_once():
    # One true action split in two detections: the larger piece is matched, the other is a false alarm.
    s = score_segments([[10, 14], [16, 29]], [10], [29])
    assert s.matched.tolist() == [1]
    assert s.per_action_acc_start[0] == pytest.approx(100 * (1 - 6 / 20))
    assert s.num_pred == 2 and s.precision < 1.0


def test_latency_from_decision_frames():
    s = score_segments([[10, 29], [52, 79]], [10, 50], [29, 79], decided_at=[14, 57])
    assert s.latency == pytest.approx(((14 - 10) + (57 - 50)) / 2)


def test_bad_input():
    with pytest.raises(InputError, match="ends before it starts"):
        score_segments([[10, 5]], [0], [3])
    with pytest.raises(InputError, match="decided_at"):
        score_segments([[0, 3]], [0], [3], decided_at=[1, 2])
    # A NaN or fractional bound is named (a NaN raised numpy's ValueError; 2.5 was cut to 2)
    with pytest.raises(InputError, match=r"segment \[0, nan\] is not two whole frame indices"):
        score_segments([[0, float("nan")]], [0], [3])
    with pytest.raises(InputError, match=r"segment \[0, 2.5\] is not two whole frame indices"):
        score_segments([[0, 3]], [0], [2.5])
    assert score_segments([[0.0, 3.0]], [0], [3]).f1 == score_segments([[0, 3]], [0], [3]).f1
    with pytest.raises(InputError, match="margin"):
        score_segments([[0, 3]], [0], [3], margin=-1)


@pytest.mark.parametrize("starts, ends, labels, says", [
    (["a"], [3], None, "1-D array of frame indices"),
    ([[1, 2]], [[3, 4]], None, "1-D array"),
    ([1.5], [3], None, "non-integer"),
    ([1, 2], [3], None, "2 starts but 1 ends"),
    ([1], [3], ["A", "B"], "2 labels for 1 actions"),
    ([5], [3], None, r"action 0 \[5, 3\]"),
    ([-1], [3], None, r"action 0 \[-1, 3\]"),
    ([2], [10], None, r"action 0 \[2, 10\] is not within frames 0..9"),
    ([1, 3], [4, 6], None, "action 1 starts at 3, before action 0 ends"),
])
def test_ground_truth_is_checked(starts, ends, labels, says):
    with pytest.raises(InputError, match=says):
        check_ground_truth(np.array(starts), np.array(ends), labels, 10, "ep.npz")


def test_ground_truth_accepts_integral_floats_and_shared_boundaries():
    s, e, labels = check_ground_truth(np.array([1.0, 4.0]), np.array([4, 9]), np.array(["A", "B"]), 10, "ep")
    assert s.dtype == e.dtype == np.int64 and s.tolist() == [1, 4] and e.tolist() == [4, 9]
    assert labels == ["A", "B"]
    assert check_ground_truth([], [], None, 5, "ep")[0].shape == (0,)


def test_empty_cases():
    s = score_segments([], [10], [20])
    assert s.acc_start == 0.0 and s.f1 == 0.0 and s.recall == 0.0
    assert match_segments(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_f1_agrees_with_ruptures():
    pytest.importorskip("ruptures")
    from ruptures.metrics import precision_recall
    rng = np.random.default_rng(0)
    n = 2000
    for trial in range(50):
        # True actions 12-18 frames long, starts >= 30 apart: true change points >= 11 frames apart,
        # more than twice the margin, so any one-to-one matching rule finds the same count.
        starts = np.cumsum(rng.integers(30, 60, size=8)) + 10
        ends = starts + rng.integers(12, 19, size=8)
        jitter = rng.integers(-5, 6, size=(8, 2))
        keep = rng.random(8) > 0.2
        pred = np.stack([starts, ends], -1)[keep] + jitter[keep]
        pred[:, 1] = np.maximum(pred[:, 1], pred[:, 0])
        s = score_segments(pred, starts, ends, margin=3)
        true_cp = change_points(np.stack([starts, ends], -1)).tolist() + [n]
        pred_cp = change_points(pred).tolist() + [n]
        # ruptures counts |d| < margin as a hit; ours counts |d| <= margin (integers: margin + 1).
        p, r = precision_recall(true_cp, pred_cp, margin=3 + 1)
        assert s.precision == pytest.approx(p), trial
        assert s.recall == pytest.approx(r), trial
