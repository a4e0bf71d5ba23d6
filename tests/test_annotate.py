"""Tests for the simulated annotator (offroadlib.data.annotate)."""
from __future__ import annotations

import numpy as np
import pytest

from offroadlib.data.annotate import box_purity, simulate_anchors


def _stripes(h: int = 120, w: int = 200) -> np.ndarray:
    """Four vertical bands (ids 0, 1, 2, 3) under a sky band (id 255) in the top quarter."""
    m = np.repeat(np.repeat(np.arange(4), w // 4)[None], h, 0).astype(np.int32)
    m[: h // 4] = 255
    return m


def _purity(mask: np.ndarray, box: np.ndarray, groups=None) -> tuple[float, np.ndarray]:
    x, y, w, h = box.astype(int)
    crop = mask[y:y + h, x:x + w].ravel()
    if groups is not None:
        crop = np.vectorize(lambda c: groups.get(int(c), int(c)))(crop)
    vals, cnt = np.unique(crop, return_counts=True)
    return cnt.max() / crop.size, vals[cnt.argmax()]


def test_box_purity_matches_brute_force():
    rng = np.random.default_rng(1)
    m = rng.integers(0, 3, (13, 17))
    onehot = m[None] == np.arange(3)[:, None, None]
    got = box_purity(onehot, 4)
    assert got.shape == (3, 10, 14)
    for g in range(3):
        for y in (0, 5, 9):
            for x in (0, 7, 13):
                assert got[g, y, x] == pytest.approx((m[y:y + 4, x:x + 4] == g).mean())


def test_anchors_pure_inside_and_spread():
    m = _stripes()
    boxes, labels = simulate_anchors(m, n=20, box_size=16, rng=3, ignore_ids=(255,))
    assert boxes.shape == (20, 4) and boxes.dtype == np.float32 and labels.dtype == np.int64
    assert np.all(boxes[:, 2:] == 16)
    assert np.all(boxes[:, 0] >= 0) and np.all(boxes[:, 0] + 16 <= 200)
    assert np.all(boxes[:, 1] >= 0) and np.all(boxes[:, 1] + 16 <= 120)
    classes = []
    for b in boxes:
        p, c = _purity(m, b)
        assert p >= 0.9 and c != 255
        x, y = b[:2].astype(int)
        assert not np.any(m[y:y + 16, x:x + 16] == 255)        # sky never inside a box
        classes.append(c)
    classes = np.asarray(classes)
    # every visible class gets at least two anchors; labels are a bijection of classes
    assert all((classes == c).sum() >= 2 for c in range(4))
    pairs = set(zip(classes.tolist(), labels.tolist()))
    assert len(pairs) == 4 and set(labels.tolist()) == {0, 1, 2, 3}


def test_boxes_do_not_overlap_heavily():
    m = _stripes()
    boxes, _ = simulate_anchors(m, n=20, box_size=16, rng=0, ignore_ids=(255,), max_overlap=0.25)
    x, y = boxes[:, 0], boxes[:, 1]
    ix = np.clip(16 - np.abs(x[:, None] - x[None]), 0, None)
    iy = np.clip(16 - np.abs(y[:, None] - y[None]), 0, None)
    inter = ix * iy / 256.0
    np.fill_diagonal(inter, 0)
    assert inter.max() <= 0.25 + 1e-6


def test_fresh_permutation_per_call():
    m = _stripes()
    maps = set()
    for seed in range(8):
        boxes, labels = simulate_anchors(m, n=12, box_size=16, rng=seed, ignore_ids=(255,))
        cls = [int(_purity(m, b)[1]) for b in boxes]
        maps.add(tuple(sorted(set(zip(cls, labels.tolist())))))
    assert len(maps) >= 4          # the class -> label map is not constant across frames


def test_same_seed_same_anchors():
    m = _stripes()
    a = simulate_anchors(m, rng=5, box_size=16, ignore_ids=(255,))
    b = simulate_anchors(m, rng=np.random.default_rng(5), box_size=16, ignore_ids=(255,))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_groups_merge_classes():
    m = _stripes()
    groups = {0: 0, 1: 0, 2: 1, 3: 1}
    boxes, labels = simulate_anchors(m, n=16, box_size=16, rng=2, ignore_ids=(255,), groups=groups)
    assert set(labels.tolist()) == {0, 1}
    for b, lab in zip(boxes, labels):
        p, g = _purity(m, b, groups)
        assert p >= 0.9
    g_of = np.array([_purity(m, b, groups)[1] for b in boxes])
    for lab in (0, 1):
        assert len(set(g_of[labels == lab].tolist())) == 1
    # a box straddling the 1|2 border (two groups) would be impure: none does
    x = boxes[:, 0]
    assert not np.any((x <= 98) & (x + 16 >= 102))     # >= 2 columns of each group: purity <= 14/16


def test_region_and_bottom_preference():
    m = np.zeros((200, 200), np.int32)
    boxes, _ = simulate_anchors(m, n=20, box_size=16, rng=0, region=(20, 40, 180, 200))
    assert np.all(boxes[:, 0] >= 20) and np.all(boxes[:, 0] + 16 <= 180)
    assert np.all(boxes[:, 1] >= 40) and np.all(boxes[:, 1] + 16 <= 200)
    centre_y = boxes[:, 1] + 8
    assert (centre_y >= 100).mean() > 0.5          # bottom half preferred (weight 3 vs 1)


def test_empty_and_errors():
    m = np.full((50, 50), 255, np.int32)
    b, lab = simulate_anchors(m, ignore_ids=(255,), box_size=8)
    assert b.shape == (0, 4) and lab.shape == (0,)
    b, lab = simulate_anchors(np.zeros((50, 50), np.int32), n=0)
    assert b.shape == (0, 4)
    with pytest.raises(ValueError):
        simulate_anchors(np.zeros((5, 5, 3), np.int32))
    with pytest.raises(ValueError):
        simulate_anchors(np.zeros((50, 50), np.int32), purity=1.5)


def test_small_classes_without_room_are_skipped():
    m = np.zeros((100, 100), np.int32)
    m[10:14, 10:14] = 7            # too small for any pure 16 px box
    boxes, labels = simulate_anchors(m, n=10, box_size=16, rng=0)
    assert len(boxes) > 0
    for b in boxes:
        assert _purity(m, b)[1] == 0
    assert set(labels.tolist()) == {0}
