"""Numerical guards: degenerate K-means (empty clusters, K > anchors), frames with no valid window,
all-void masks, grid cells with zero votes. Undefined values are marked unknown (-1 / valid False /
confidence 0), never NaN in a map; scores over nothing are the documented NaN, written as strict JSON."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offroadlib.method.cluster import assign, fit_centres
from offroadlib.mapping.scores import score_map
from offroadlib.mapping.bev import BevGrid, SemanticMap
from offroadlib.evaluation.metrics import confusion, hungarian_scores
from offroadlib.inference.segment import segment_exact, window_centers


# --- K-means ---------------------------------------------------------------------------------------------
def test_k_larger_than_anchors_refused(fault):
    f = np.random.default_rng(0).normal(size=(5, 4))
    fault.refuses(lambda: fit_centres(f, k=6), ["k = 6", "5 anchors"], name="K > number of anchors")
    fault.refuses(lambda: fit_centres(np.repeat(f[:2], 10, 0), k=3), ["k = 3", "2 distinct"], name="K > distinct anchors")
    fault.refuses(lambda: fit_centres(np.zeros((0, 4)), k=2), ["k = 2", "0 distinct"], name="no anchors at all")
    fault.refuses(lambda: fit_centres(f, k=1), ["k must be >= 2"], name="K = 1")
    g = f.copy()
    g[2, 1] = np.nan
    fault.refuses(lambda: fit_centres(g, k=2), ["NaN"], name="NaN feature")
    g[2, 1] = np.inf
    fault.refuses(lambda: fit_centres(g, k=2), ["inf"], name="inf feature")


def test_shape_errors_are_offroad_errors(fault):
    f = np.random.default_rng(0).normal(size=(5, 4))
    fault.refuses(lambda: fit_centres(f[:, 0], k=2), ["features", "(N, D)"], name="1-D features")


@settings(max_examples=25, deadline=None, derandomize=True)
@given(n_distinct=st.integers(2, 5), reps=st.lists(st.integers(1, 30), min_size=5, max_size=5),
       k_off=st.integers(0, 3), seed=st.integers(0, 3))
def test_degenerate_kmeans_gives_finite_unit_centres(n_distinct, reps, k_off, seed):
    """Heavily duplicated anchors (empty clusters are likely): K <= distinct rows gives K finite unit centres,
    every distinct row is assigned, and the same seed gives the same centres."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(n_distinct, 3))
    f = np.repeat(base, reps[:n_distinct], axis=0)
    k = max(2, n_distinct - k_off)
    c = fit_centres(f, k=k, seed=seed, n_init=2)
    assert c.shape == (k, 3) and np.all(np.isfinite(c))
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0, atol=1e-5)
    lab, sim, margin = assign(f.astype(np.float32), c)
    assert lab.min() >= 0 and lab.max() < k and np.all(np.isfinite(sim)) and np.all(margin >= -1e-6)
    np.testing.assert_array_equal(c, fit_centres(f, k=k, seed=seed, n_init=2))


def test_assign_without_centres_refused(fault):
    fault.refuses(lambda: assign(np.ones((3, 4), np.float32), np.zeros((0, 4), np.float32)), ["centres", "K = 0"],
                  name="assign with K = 0")


# --- segmentation: frames with no valid window ---------------------------------------------------------------
def test_frame_with_no_valid_window_is_all_unknown():
    calls = []

    def embed(img, c):
        calls.append(len(c))
        return np.ones((len(c), 3), np.float32)

    img = np.zeros((20, 20, 3), np.uint8)
    with pytest.warns(RuntimeWarning, match="no window"):
        s = segment_exact(embed, img, np.eye(3, dtype=np.float32), roi="bottom_half", fg_size=16)
    assert s.n_windows == 0 and not s.valid.any() and (s.labels == -1).all()
    assert np.all(np.isfinite(s.similarity)) and np.all(s.similarity == 0) and np.all(s.margin == 0)
    assert sum(calls) == 0
    c, g = window_centers(20, 20, "bottom_half", 3, 16)
    assert c.shape == (0, 2) and g.n_windows == 0


def test_bad_windows_and_rois_refused(fault):
    img = np.zeros((20, 20, 3), np.uint8)
    e = lambda im, c: np.ones((len(c), 3), np.float32)  # noqa: E731
    cen = np.eye(3, dtype=np.float32)
    fault.refuses(lambda: segment_exact(e, img, cen, roi=(30, 30, 40, 40)), ["roi", "empty"], name="ROI outside the image")
    fault.refuses(lambda: segment_exact(e, img, cen, roi="top_third"), ["roi", "top_third"], name="unknown ROI")
    fault.refuses(lambda: segment_exact(e, img, cen, stride=0), ["stride"], name="stride 0")
    fault.refuses(lambda: segment_exact(e, img, cen, border="wrap"), ["border"], name="unknown border")


def test_segment_shape_errors_are_offroad_errors(fault):
    img = np.zeros((20, 20, 3), np.uint8)
    cen = np.eye(3, dtype=np.float32)
    fault.refuses(lambda: segment_exact(lambda im, c: np.ones((len(c), 3), np.float32), img[..., 0], cen), ["image"],
                  name="greyscale (H, W) image")


# --- metrics: all-void masks ------------------------------------------------------------------------------------
def test_all_void_masks_score_documented_nan_not_a_crash():
    pred = np.zeros((6, 6), np.int64)
    gt = np.full((6, 6), 255)
    r = hungarian_scores([pred, pred], [gt, gt], ignore_ids=[255])
    assert r["n_pixels"] == 0 and r["per_class_iou"] == {} and r["mapping"] == {}
    assert np.isnan(r["accuracy"]) and np.isnan(r["miou"])  # documented: NaN when nothing is counted
    assert confusion(np.full((6, 6), -1), np.zeros((6, 6), int), 2, 2).sum() == 0  # nothing segmented


def test_nan_scores_are_written_as_strict_json(tmp_path):
    from offroadlib.io import write_json

    r = hungarian_scores(np.zeros((3, 3), np.int64), np.full((3, 3), 9), ignore_ids=[9])
    p = write_json(tmp_path / "metrics.json", {"miou": r["miou"], "acc": r["accuracy"], "inf": float("inf")})

    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")

    doc = json.loads(p.read_text(), parse_constant=refuse)
    assert doc == {"miou": None, "acc": None, "inf": None}


# --- mapping: cells with zero votes -------------------------------------------------------------------------------
def _map():
    m = SemanticMap(BevGrid((4.0, 4.0), 1.0), n_labels=3, keep_points=True)
    return m


def test_zero_vote_cells_are_unknown_never_nan(tmp_path):
    m = _map()
    c = m.add_points(np.array([[np.nan, 0.0], [np.inf, 1.0], [100.0, 0.0], [0.5, 0.5], [-1.5, -1.5], [-1.5, -1.5]]),
                     np.array([0, 1, 2, -1, 2, 1]))
    assert c["n_in"] == c["unlabelled"] + c["outside_grid"] + c["accumulated"] == 6
    assert c["outside_grid"] == 3 and c["accumulated"] == 2
    lab, conf = m.label_map(), m.confidence()
    assert (lab == -1).sum() == 15 and lab[0, 0] == 1  # the tie 2 vs 1 goes to the lower id
    assert np.all(np.isfinite(conf)) and conf[0, 0] == 0.5 and np.all(conf[lab == -1] == 0)
    l2, c2 = m.lookup(np.array([[np.nan, np.nan], [1.5, 1.5], [-1.5, -1.5]]))
    assert l2.tolist() == [-1, -1, 1] and c2.tolist() == [0.0, 0.0, 0.5]
    el, ec, _ = m.crop_ego(np.eye(4), size=(2.0, 2.0))
    assert np.all(np.isfinite(ec)) and set(np.unique(el)) <= {-1, 1}
    paths = m.save(tmp_path / "map")
    from skimage import io as skio

    conf_png = skio.imread(paths["confidence_png"])
    assert conf_png.dtype == np.uint8 and conf_png.max() == 128 and (conf_png == 0).sum() == 15
    r = score_map(_map(), np.zeros((4, 4), np.uint8), {"origin": (-2.0, -2.0), "resolution": 1.0})
    assert r["n_cells"] == 0 and np.isnan(r["accuracy"])  # documented: NaN when there is no cell


def test_bad_votes_refused():
    m = _map()
    with pytest.raises(ValueError, match="labels must be in"):
        m.add_points(np.zeros((2, 2)), np.array([0, 3]))
    with pytest.raises(ValueError, match="integers"):
        m.add_points(np.zeros((2, 2)), np.array([0.5, 1.0]))
    with pytest.raises(ValueError, match=r"\(N, 2\+\)"):
        m.add_points(np.zeros(2), np.array([0, 1]))
    assert m.counts.sum() == 0  # a refused batch adds nothing


def test_empty_map_to_ply_refused_cleanly(tmp_path, fault):
    fault.refuses(lambda: _map().to_ply(tmp_path / "empty.ply"), ["empty.ply", "no points"], watch=[tmp_path],
                  name="PLY of an empty map")
