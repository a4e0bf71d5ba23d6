"""Tests for offroadlib.evaluation.metrics against slow references, sklearn and hand-built confusion matrices."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score, rand_score

from offroadlib.errors import OffroadError
from offroadlib.evaluation.metrics import (anchor_accuracy, confusion, hungarian_from_confusion, hungarian_scores,
                                per_frame_anchor_scores)


def _slow_R(labels, clusters):
    n, ok = len(labels), 0
    for i, j in itertools.permutations(range(n), 2):
        ok += (labels[i] == labels[j]) == (clusters[i] == clusters[j])
    return ok / (n * (n - 1))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 4)), min_size=2, max_size=25))
def test_anchor_accuracy_equals_slow_reference_and_rand_score(pairs):
    lab, clu = map(np.array, zip(*pairs))
    r = anchor_accuracy(lab, clu)
    assert r == pytest.approx(_slow_R(lab, clu), abs=1e-12)
    assert r == pytest.approx(rand_score(lab, clu), abs=1e-12)


def test_anchor_accuracy_known_values():
    assert anchor_accuracy([0, 0, 1, 1], [3, 3, 9, 9]) == 1.0          # relabelling invariant
    assert anchor_accuracy([0, 0, 1, 1], [0, 0, 0, 0]) == pytest.approx(4 / 12)
    assert anchor_accuracy([0, 1, 2], [0, 1, 2]) == 1.0
    assert anchor_accuracy([0], [5]) == 1.0
    with pytest.raises(OffroadError):
        anchor_accuracy([0, 1], [0])


def test_per_frame_scores_mean_over_frames_not_pooled():
    # frame 'a' perfect, frame 'b' all in one cluster; label ids reused across frames
    labels = np.array([0, 0, 1, 1, 0, 0, 1, 1, 7])
    clusters = np.array([2, 2, 5, 5, 1, 1, 1, 1, 3])
    frames = np.array(["a"] * 4 + ["b"] * 4 + ["c"])  # 'c' has one anchor: not scored
    s = per_frame_anchor_scores(labels, clusters, frames)
    assert s["n_frames"] == 2
    assert s["accuracy"] == pytest.approx((1.0 + 4 / 12) / 2)
    assert s["ari"] == pytest.approx((1.0 + adjusted_rand_score([0, 0, 1, 1], [1, 1, 1, 1])) / 2)
    assert s["nmi"] == pytest.approx((1.0 + normalized_mutual_info_score([0, 0, 1, 1], [1, 1, 1, 1])) / 2)
    assert [r["frame"] for r in s["per_frame"]] == ["a", "b"]
    # pooled over frames the score would differ: the mean over frames is what the paper reports
    assert s["accuracy"] != pytest.approx(rand_score(labels[:8], clusters[:8]))
    empty = per_frame_anchor_scores([0], [0], [0])
    assert empty["n_frames"] == 0 and np.isnan(empty["accuracy"])


def test_confusion_ignores_and_valid_and_lists():
    pred = np.array([[0, 1, 1], [2, -1, 0]])
    gt = np.array([[0, 1, 255], [1, 1, 0]])
    c = confusion(pred, gt, 3, 2, ignore=[255])
    assert c.tolist() == [[2, 0], [0, 1], [0, 1]]
    v = np.array([[True, True, True], [False, False, False]])
    assert confusion([pred, pred], [gt, gt], 3, 2, [255], [v, v]).tolist() == [[2, 0], [0, 2], [0, 0]]
    with pytest.raises(OffroadError, match="class id"):
        confusion(pred, gt, 3, 2)            # 255 not ignored
    with pytest.raises(OffroadError, match="cluster id"):
        confusion(pred, gt, 2, 2, [255])
    with pytest.raises(OffroadError, match="shape"):
        confusion(pred, gt[:, :2], 3, 2)


def test_hungarian_known_square_and_permuted():
    conf = np.array([[0, 50, 0], [40, 0, 10], [0, 0, 30]])
    r = hungarian_from_confusion(conf)
    assert r["mapping"] == {0: 1, 1: 0, 2: 2}
    assert r["accuracy"] == pytest.approx(120 / 130)
    # IoU: class0 40/(40+10)=0.8, class1 1.0, class2 30/(40)=0.75
    assert r["per_class_iou"] == pytest.approx({0: 0.8, 1: 1.0, 2: 0.75})
    assert r["miou"] == pytest.approx((0.8 + 1 + 0.75) / 3)


def test_hungarian_rectangular_more_clusters_and_more_classes():
    # 3 clusters, 2 classes: cluster 2 unmatched -> its pixels wrong
    r = hungarian_from_confusion(np.array([[10, 0], [0, 10], [5, 5]]))
    assert r["accuracy"] == pytest.approx(20 / 30)
    assert r["per_class_iou"] == pytest.approx({0: 10 / 15, 1: 10 / 15})
    assert set(r["mapping"]) == {0, 1}
    # 1 cluster, 3 classes (class 2 absent in gt): unmatched present class has IoU 0, absent not averaged
    r = hungarian_from_confusion(np.array([[6, 4, 0]]))
    assert r["mapping"] == {0: 0} and r["accuracy"] == pytest.approx(0.6)
    assert r["per_class_iou"] == pytest.approx({0: 0.6, 1: 0.0})
    assert r["miou"] == pytest.approx(0.3)


def test_hungarian_scores_one_matching_over_all_frames():
    # frame 1 alone prefers 0->A, frame 2 alone 0->B; the pooled matching is one mapping
    g1, p1 = np.array([[0, 0, 0, 1]]), np.array([[0, 0, 0, 1]])
    g2, p2 = np.array([[0, 1, 1]]), np.array([[1, 0, 0]])
    r = hungarian_scores([p1, p2], [g1, g2])
    assert r["confusion"].tolist() == [[3, 2], [1, 1]]
    assert r["mapping"] == {0: 0, 1: 1}
    assert r["accuracy"] == pytest.approx(4 / 7)
    perfect = hungarian_scores(np.array([[2, 2, 0]]), np.array([[9, 9, 4]]), ignore_ids=[255])
    assert perfect["accuracy"] == 1.0 and perfect["miou"] == 1.0 and perfect["mapping"] == {0: 4, 2: 9}
    nothing = hungarian_scores(np.full((2, 2), -1), np.zeros((2, 2), int))
    assert np.isnan(nothing["accuracy"])


def test_hungarian_cluster_left_to_absent_class_is_unmatched():
    r = hungarian_from_confusion(np.array([[5, 0, 0], [0, 5, 0], [3, 0, 0]]))  # class 2 never in gt
    assert r["mapping"] == {0: 0, 1: 1}
    assert r["accuracy"] == pytest.approx(10 / 13)
    assert r["per_class_iou"] == pytest.approx({0: 5 / 8, 1: 1.0})
