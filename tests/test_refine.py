import numpy as np
import pytest

from offroadlib.errors import OffroadError
from offroadlib.inference.refine import majority_vote, refine_labels, superpixels


def test_majority_vote_known_value_and_roi_kept():
    lab = np.array([[0, 0, 1, -1], [2, 2, 2, 1]])
    seg = np.array([[0, 0, 0, 0], [1, 1, 1, 1]])
    assert majority_vote(lab, seg).tolist() == [[0, 0, 0, -1], [2, 2, 2, 2]]


def test_majority_vote_matches_loop_reference():
    rng = np.random.default_rng(0)
    lab = rng.integers(-1, 4, (30, 40))
    seg = rng.integers(0, 25, (30, 40))
    out = majority_vote(lab, seg, 4)
    for s in range(25):
        sel = (seg == s) & (lab >= 0)
        if sel.any():
            votes = np.bincount(lab[sel], minlength=4)
            assert (out[sel] == votes.argmax()).all()
    assert (out[lab < 0] == -1).all()


def test_refine_fixes_blocky_border():
    img = np.zeros((40, 40, 3), np.uint8)
    img[:, 20:] = 255
    lab = np.zeros((40, 40), np.int64)
    lab[:, 24:] = 1  # border 4 px off the true edge at 20
    truth = (np.arange(40) >= 20)[None].repeat(40, 0)
    out = refine_labels(img, lab, "slic", n_segments=8)
    assert (out == truth).mean() > 0.97 > (lab == truth).mean()
    out = refine_labels(img, lab, "felzenszwalb")
    assert (out == truth).mean() > (lab == truth).mean()


def test_bad_inputs():
    with pytest.raises(OffroadError):
        majority_vote(np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(OffroadError):
        superpixels(np.zeros((4, 4, 3), np.uint8), "watershed")
