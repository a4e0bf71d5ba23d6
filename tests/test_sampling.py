"""Sampling: same frame, positive of the query's label (another anchor when one exists), negatives of
other labels only, centres inside the source boxes, single-label frames skipped, seeded."""
from __future__ import annotations

import numpy as np
import pytest

from offroadlib.errors import OffroadError
from offroadlib.method.sampling import AnchorTable


def _table():
    b = lambda n, x0: np.array([[x0 + 20 * i, 10, 12, 8] for i in range(n)])  # noqa: E731
    boxes = [b(4, 0), b(4, 100), b(2, 0), np.zeros((0, 4))]
    labels = [np.array([0, 0, 1, 2]), np.array([5, 5, 5, 7]), np.array([3, 3]), np.zeros(0)]
    return AnchorTable(boxes, labels)


def test_draw_rules():
    t = _table()
    assert len(t) == 8 and t.skipped_frames == [2]
    d = t.draw(3000, n_neg=6, jitter=5.0, rng=np.random.default_rng(0))
    assert d.centers.shape == (3000, 8, 2) and d.frame.shape == (3000, 8) and d.neg_anchor.shape == (3000, 6)
    q, p, n = d.query_anchor, d.pos_anchor, d.neg_anchor
    assert (d.frame == t.frame[q][:, None]).all()  # every patch from the query's frame
    assert (t.label[p] == t.label[q]).all() and (t.label[n] != t.label[q][:, None]).all()
    alone = t.g_count[q] == 1
    assert (p[alone] == q[alone]).all() and (p[~alone] != q[~alone]).all()  # own box only when alone
    rows = np.concatenate([q[:, None], p[:, None], n], axis=1)
    box = t.box[rows]
    inside = (d.centers >= box[..., :2]) & (d.centers <= box[..., :2] + box[..., 2:] - 1)
    assert inside.all()
    np.testing.assert_allclose(d.centers[:, 0], t.center[q])  # query not jittered
    assert np.abs(d.centers[:, 1] - t.center[p]).max() > 1.0  # positives are jittered
    # frame 1, label 5 queries: negatives all from the single label-7 anchor; label-7 queries: 3 choices
    f1 = (t.frame[q] == 1) & (t.label[q] == 7)
    assert set(np.unique(n[f1])) == set(np.flatnonzero((t.frame == 1) & (t.label == 5)))
    counts = np.bincount(n[f1].ravel(), minlength=len(t))[(t.frame == 1) & (t.label == 5)]
    assert counts.min() > 0.25 * counts.sum() / 3  # roughly uniform


def test_seeded_and_zero_batch():
    t = _table()
    a = t.draw(50, 4, 3.0, np.random.default_rng(7))
    b = t.draw(50, 4, 3.0, np.random.default_rng(7))
    c = t.draw(50, 4, 3.0, np.random.default_rng(8))
    assert np.array_equal(a.centers, b.centers) and not np.array_equal(a.centers, c.centers)
    z = t.draw(0, 4, 3.0, np.random.default_rng(0))
    assert z.centers.shape == (0, 6, 2)


def test_errors():
    with pytest.raises(OffroadError, match="two or more labels"):
        AnchorTable([np.zeros((2, 4)) + [0, 0, 4, 4]], [np.array([1, 1])])
    with pytest.raises(OffroadError, match="boxes for"):
        AnchorTable([np.zeros((2, 4))], [np.array([1, 2, 3])])
    with pytest.raises(OffroadError, match="n_neg"):
        _table().draw(4, 0, 1.0, np.random.default_rng(0))
