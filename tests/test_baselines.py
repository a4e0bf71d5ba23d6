"""Tests for offroadlib.evaluation.baselines: random-init encoder and hand-made Lab + LBP features."""
import numpy as np
import pytest
import torch
from skimage.color import rgb2gray, rgb2lab
from skimage.feature import local_binary_pattern

from offroadlib.evaluation.baselines import HandcraftedEmbed, handcrafted_embed_fn, random_encoder
from offroadlib.method.cluster import assign, fit_centres
from offroadlib.errors import OffroadError


def _slow_window(img, cx, cy, size, n_bins=10):
    """Reference: crop one window from the symmetric-padded Lab / LBP planes and compute its stats."""
    lab = rgb2lab(img)
    codes = local_binary_pattern(np.round(rgb2gray(img) * 255).astype(np.uint8), 8, 1.0, method="uniform")
    p = size + 2
    lab = np.pad(lab, ((p, p), (p, p), (0, 0)), mode="symmetric")
    codes = np.pad(codes, p, mode="symmetric")
    x0 = int(np.floor(cx + 0.5 - size / 2)) + p
    y0 = int(np.floor(cy + 0.5 - size / 2)) + p
    w = lab[y0:y0 + size, x0:x0 + size].reshape(-1, 3)
    h = np.bincount(codes[y0:y0 + size, x0:x0 + size].astype(int).ravel(), minlength=n_bins) / size ** 2
    return np.r_[w.mean(0), w.std(0), h]


def test_raw_features_match_slow_reference_inside_and_at_borders():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    f = HandcraftedEmbed(fg_size=8, bg_scale=2.5)
    cs = np.array([[20.0, 20.0], [0.0, 0.0], [49.0, 39.0], [3.0, 37.0]])
    raw = f.raw(img, cs)
    assert raw.shape == (4, 32) and f.dim == 32
    for i, (cx, cy) in enumerate(cs):  # loop over 4 windows in the test reference only
        np.testing.assert_allclose(raw[i, :16], _slow_window(img, cx, cy, 8), atol=1e-6)
        np.testing.assert_allclose(raw[i, 16:], _slow_window(img, cx, cy, 20), atol=1e-6)


def test_embed_unit_rows_fg_only_and_cached_image():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (30, 30, 3), dtype=np.uint8)
    f = handcrafted_embed_fn(fg_size=6, bg_scale=None)
    z = f(img, rng.uniform(0, 29, (100, 2)))
    assert z.shape == (100, 16) and z.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1, atol=1e-5)
    assert f(img, np.zeros((0, 2))).shape == (0, 16)
    img2 = img.copy(); img2[0, 0] = 255 - img2[0, 0]   # same id-like shape, new content
    a, b = f.raw(img, [[0.0, 0.0]]), f.raw(img2, [[0.0, 0.0]])
    assert not np.allclose(a, b)  # the cache keys on content, not on the array's identity


def test_fit_standardises_training_windows():
    rng = np.random.default_rng(3)
    imgs = [rng.integers(0, 256, (32, 32, 3), dtype=np.uint8) for _ in range(2)]
    cs = [rng.uniform(0, 31, (50, 2)) for _ in range(2)]
    f = HandcraftedEmbed(fg_size=8, bg_scale=2).fit(imgs, cs)
    std = np.concatenate([(f.raw(i, c) - f.mean) / f.std for i, c in zip(imgs, cs)])
    np.testing.assert_allclose(std.mean(0), 0, atol=1e-8)
    assert f.fitted
    with pytest.raises(OffroadError):
        f.fit(imgs, cs[:1])
    with pytest.raises(OffroadError):
        HandcraftedEmbed(fg_size=8, bg_scale=0.5)


def test_features_separate_colour_and_texture():
    """Same mean colour, smooth vs textured halves, plus a red region: three clusters found."""
    rng = np.random.default_rng(4)
    img = np.full((64, 96, 3), 128, np.uint8)
    img[:, 32:64] = np.where(rng.random((64, 32, 1)) < 0.5, 60, 196)   # texture, mean ~128
    img[:, 64:] = (200, 40, 40)
    f = HandcraftedEmbed(fg_size=8, bg_scale=None)
    xs = np.array([8.0, 16, 24, 40, 48, 56, 72, 80, 88])
    cs = np.stack(np.meshgrid(xs, np.arange(8.0, 60, 8)), -1).reshape(-1, 2)
    f.fit([img], [cs])
    z = f(img, cs)
    lab, _, _ = assign(z, fit_centres(z, k=3, seed=0))
    region = np.digitize(cs[:, 0], [32, 64])
    for r in range(3):
        assert len(set(lab[region == r])) == 1
    assert len(set(lab)) == 3


def test_random_encoder_seeded_and_distinct():
    a, b, c = random_encoder(seed=0), random_encoder(seed=0), random_encoder(seed=1)
    assert torch.equal(a.conv[0].weight, b.conv[0].weight)
    assert not torch.equal(a.conv[0].weight, c.conv[0].weight)
    state = torch.random.get_rng_state()
    random_encoder(seed=5)
    assert torch.equal(state, torch.random.get_rng_state())  # global RNG untouched
    with torch.no_grad():
        z = a(torch.rand(3, a.in_channels, a.input_size, a.input_size))
    assert z.shape == (3, a.dim) and torch.allclose(z.norm(dim=1), torch.ones(3), atol=1e-5)
