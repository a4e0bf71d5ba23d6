"""Tests for offroadlib.inference.segment: window grid, exact sliding-window labels, colouring."""
import numpy as np
import pytest

from offroadlib.errors import OffroadError
from offroadlib.colors import cluster_palette, colorize
from offroadlib.inference.segment import resolve_roi, segment_exact, window_centers


def mean_colour_embed(fg=8):
    """Cheap EmbedFn: mean RGB of the fg x fg window (vectorised through an integral image)."""
    def fn(image, centers):
        ii = np.pad(image.astype(np.float64).cumsum(0).cumsum(1), ((1, 0), (1, 0), (0, 0)))
        x0 = np.floor(centers[:, 0] + 0.5 - fg / 2).astype(int)
        y0 = np.floor(centers[:, 1] + 0.5 - fg / 2).astype(int)
        x0, y0 = np.clip(x0, 0, image.shape[1] - fg), np.clip(y0, 0, image.shape[0] - fg)
        s = ii[y0 + fg, x0 + fg] - ii[y0, x0 + fg] - ii[y0 + fg, x0] + ii[y0, x0]
        return (s / fg ** 2 + 1.0).astype(np.float32)
    fn.fg_size = fg
    fn.calls = []
    return fn


def test_resolve_roi():
    assert resolve_roi(360, 640) == (0, 180, 640, 360)
    assert resolve_roi(361, 640) == (0, 180, 640, 361)
    assert resolve_roi(100, 100, "full") == (0, 0, 100, 100)
    assert resolve_roi(100, 100, (-5, 10, 500, 50)) == (0, 10, 100, 50)
    with pytest.raises(OffroadError, match="unknown roi"):
        resolve_roi(10, 10, "top")
    with pytest.raises(OffroadError, match="empty"):
        resolve_roi(10, 10, (5, 5, 5, 9))


def test_window_centers_drop_are_block_centres_and_inside_roi():
    c, g = window_centers(60, 90, roi="bottom_half", stride=3, fg_size=9, border="drop")
    x0, y0, x1, y1 = g.roi
    assert (x0, y0, x1, y1) == (0, 30, 90, 60)
    # block centres x = 1, 4, 7, ...; windows must fit: centre in [4, 85] for 9 px
    assert c[:, 0].min() == 4 and c[:, 0].max() == 85 and c[:, 1].min() == 34 and c[:, 1].max() == 55
    assert np.all((c[:, 0] - 1) % 3 == 0) and np.all((c[:, 1] - 31) % 3 == 0)
    assert g.n_windows == len(c) == 28 * 8
    assert g.col_of_block[0] == -1 and g.col_of_block[1] == 0


def test_window_centers_clamp_covers_roi_with_unique_windows():
    c, g = window_centers(50, 50, roi="full", stride=4, fg_size=11)
    assert len(np.unique(c, axis=0)) == len(c)
    lo, hi = -0.5 + 5.5, 49.5 - 5.5
    assert c.min() >= lo and c.max() <= hi
    assert (g.col_of_block >= 0).all() and (g.row_of_block >= 0).all()
    filled = g.fill(np.arange(len(c)), -1)
    assert (filled >= 0).all()
    # every pixel's window centre is within stride/2 of it, or clamped to the inner limit
    cx = c[filled, 0]
    u = np.broadcast_to(np.arange(50)[None, :], (50, 50))
    target = np.clip((u // 4) * 4 + 1.5, lo, hi)
    assert np.allclose(cx, target)


def test_segment_exact_matches_per_pixel_reference_and_stride_blocks():
    rng = np.random.default_rng(0)
    img = np.zeros((48, 64, 3), np.uint8)
    img[:, :32] = (200, 30, 30)
    img[:, 32:] = (30, 30, 200)
    img = np.clip(img + rng.integers(0, 20, img.shape), 0, 255).astype(np.uint8)
    centres = np.array([[1.0, 0.1, 0.1], [0.1, 0.1, 1.0]])
    fn = mean_colour_embed(8)
    seg = segment_exact(fn, img, centres, roi="bottom_half", stride=3, batch=50)
    assert seg.labels.shape == (48, 64) and seg.labels.dtype == np.int64
    assert (seg.labels[:24] == -1).all() and (seg.labels[24:] >= 0).all()
    assert seg.valid[24:].all() and not seg.valid[:24].any()
    assert (seg.similarity[:24] == 0).all() and (seg.similarity[24:, :26] > 0.95).all()
    assert seg.similarity[24:, 29:35].min() < seg.similarity[24:, :26].min()  # mixed windows
    # reference: one window per pixel's block, computed directly
    c, g = window_centers(48, 64, "bottom_half", 3, 8)
    z = fn(img, c)
    ref = (z / np.linalg.norm(z, axis=1, keepdims=True)) @ (centres / np.linalg.norm(centres, axis=1, keepdims=True)).T
    np.testing.assert_array_equal(seg.labels, g.fill(ref.argmax(1), -1))
    # left is red (0) and right blue (1), away from the boundary
    assert (seg.labels[24:, :26] == 0).all() and (seg.labels[24:, 38:] == 1).all()
    # each stride x stride block is constant
    blocks = seg.labels[24:48, 0:63].reshape(8, 3, 21, 3)
    assert (blocks == blocks[:, :1, :, :1]).all()
    assert seg.n_windows == len(c) and seg.seconds > 0 and (seg.margin[24:] >= 0).all()


def test_segment_exact_tiny_roi_warns_and_returns_minus_one():
    img = np.zeros((20, 20, 3), np.uint8)
    with pytest.warns(RuntimeWarning, match="no window"):
        seg = segment_exact(mean_colour_embed(8), img, np.eye(3), roi=(0, 0, 20, 5))
    assert (seg.labels == -1).all() and not seg.valid.any() and seg.n_windows == 0


def test_segment_exact_checks_embed_output():
    bad = lambda im, c: np.zeros((len(c), 4), np.float32)  # noqa: E731  D=4 but centres D=3
    with pytest.raises(ValueError, match="embed_fn output"):
        segment_exact(bad, np.zeros((20, 20, 3), np.uint8), np.eye(3), roi="full", fg_size=4)


def test_palette_and_colorize():
    p = cluster_palette(25)
    assert p.shape == (25, 3) and p.dtype == np.uint8
    assert len(np.unique(p, axis=0)) == 25
    np.testing.assert_array_equal(cluster_palette(6), p[:6])
    lab = np.array([[-1, 0], [2, 1]])
    rgb = colorize(lab, p[:3])
    assert rgb.shape == (2, 2, 3) and rgb[0, 0].tolist() == [0, 0, 0]
    assert rgb[1, 0].tolist() == p[2].tolist()
    with pytest.raises(OffroadError, match="no colour"):
        colorize(lab, p[:2])


def test_segment_exact_drop_border_and_window_from_embed_fn():
    img = np.zeros((30, 30, 3), np.uint8)
    img[:, :15, 0] = 255
    fn = mean_colour_embed(6)              # fg_size 6 taken from the embed function
    seg = segment_exact(fn, img, np.array([[1.0, 1, 1], [1, 0, 0]]), roi="full", stride=3, border="drop")
    # block centres 1, 4, ..., 28: a 6 px window fits for centres 2.5..26.5 -> blocks 1..8 kept
    assert (seg.labels[:, :3] == -1).all() and (seg.labels[:, 27:] == -1).all()
    assert (seg.labels[3:27, 3:27] >= 0).all() and seg.valid.sum() == 24 * 24
    assert seg.n_windows == 8 * 8
    assert (seg.labels[3:27, 3:12] == 1).all() and (seg.labels[3:27, 18:27] == 0).all()


def test_segment_exact_stride_one_is_per_pixel():
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (20, 24, 3), dtype=np.uint8)
    fn = mean_colour_embed(4)
    cent = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])
    seg = segment_exact(fn, img, cent, roi=(2, 2, 22, 18), stride=1, border="drop")
    ys, xs = np.mgrid[2:18, 2:22]
    # stride 1 + drop: a window at every pixel whose 4 px window [u - 2, u + 2] lies in the ROI
    # [1.5, 21.5] x [1.5, 17.5]: u = 4..19, v = 4..15
    inner = seg.valid
    c = np.stack([xs[inner[2:18, 2:22]], ys[inner[2:18, 2:22]]], 1).astype(np.float32)
    z = fn(img, c)
    np.testing.assert_array_equal(seg.labels[inner], (z / np.linalg.norm(z, axis=1, keepdims=True)).argmax(1))
    assert seg.n_windows == inner.sum() == 16 * 12 and (np.flatnonzero(inner.any(0)) == np.arange(4, 20)).all()
