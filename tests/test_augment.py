"""Augmentation: one draw per sample applied identically to both halves, seeded, each op checked."""
from __future__ import annotations

import pytest
import torch

from offroadlib.method.augment import AugmentConfig, apply_params, augment, draw_params
from offroadlib.errors import OffroadError

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
NEUTRAL = AugmentConfig(hflip=0, vflip=0, grey=0, brightness=0, contrast=0, saturation=0)


def _x(b=8, seed=0):
    return torch.rand(b, 6, 16, 16, generator=torch.Generator().manual_seed(seed)) * 0.8 + 0.1


@pytest.mark.parametrize("device", DEVICES)
def test_halves_get_identical_transforms(device):
    x = _x().to(device)
    cfg = AugmentConfig(hue=0.1)
    y, p = augment(x, cfg, torch.Generator().manual_seed(3))
    assert y.device.type == device and y.shape == x.shape
    # each half alone, replaying the same params, gives the same result: one transform for both halves
    torch.testing.assert_close(y[:, :3], apply_params(x[:, :3], p), atol=1e-6, rtol=0)
    torch.testing.assert_close(y[:, 3:], apply_params(x[:, 3:], p), atol=1e-6, rtol=0)
    same = torch.cat([x[:, :3], x[:, :3]], 1)  # equal halves stay equal
    z = apply_params(same, p)
    torch.testing.assert_close(z[:, :3], z[:, 3:], atol=0, rtol=0)
    assert not torch.allclose(y, x)


def test_each_operation():
    x = _x(2)
    n = draw_params(2, NEUTRAL, torch.Generator().manual_seed(0))
    torch.testing.assert_close(apply_params(x, n), x, atol=1e-6, rtol=0)
    flip = {**n, "hflip": torch.tensor([True, False])}
    y = apply_params(x, flip)
    torch.testing.assert_close(y[0], x[0].flip(-1), atol=1e-6, rtol=0)
    torch.testing.assert_close(y[1], x[1], atol=1e-6, rtol=0)
    y = apply_params(x, {**n, "vflip": torch.tensor([True, True])})
    torch.testing.assert_close(y, x.flip(-2), atol=1e-6, rtol=0)
    y = apply_params(x, {**n, "grey": torch.tensor([True, False])})
    assert torch.allclose(y[0, 0], y[0, 1]) and torch.allclose(y[0, 3], y[0, 5]) and not torch.allclose(y[1, 0], y[1, 1])
    y = apply_params(x, {**n, "brightness": torch.tensor([0.5, 1.0])})
    torch.testing.assert_close(y[0], x[0] * 0.5, atol=1e-6, rtol=0)


def test_draws_seeded_and_in_range():
    cfg = AugmentConfig()
    a = draw_params(5000, cfg, torch.Generator().manual_seed(1))
    b = draw_params(5000, cfg, torch.Generator().manual_seed(1))
    c = draw_params(5000, cfg, torch.Generator().manual_seed(2))
    assert all(torch.equal(a[k], b[k]) for k in a) and not torch.equal(a["brightness"], c["brightness"])
    for k in ("brightness", "contrast", "saturation"):
        assert 0.6 <= float(a[k].min()) and float(a[k].max()) <= 1.4
    assert float(a["grey"].float().mean()) == pytest.approx(0.2, abs=0.03)
    assert float(a["hflip"].float().mean()) == pytest.approx(0.5, abs=0.03)
    assert torch.equal(a["hue"], torch.zeros(5000))  # hue off by default (paper)


def test_shapes_and_errors():
    g = torch.Generator().manual_seed(0)
    assert augment(torch.rand(0, 6, 8, 8), AugmentConfig(), g)[0].shape == (0, 6, 8, 8)
    y, _ = augment(torch.rand(1, 3, 8, 8), AugmentConfig(), g)
    assert y.shape == (1, 3, 8, 8) and 0 <= float(y.min()) and float(y.max()) <= 1
    with pytest.raises(OffroadError, match="3k"):
        augment(torch.rand(2, 4, 8, 8), AugmentConfig(), g)
    with pytest.raises(OffroadError, match="probability"):
        AugmentConfig(grey=2)
    with pytest.raises(OffroadError, match="hue"):
        AugmentConfig(hue=0.7)


@pytest.mark.parametrize("device", DEVICES)
def test_fused_equals_kornia_reference_without_clamping(device):
    """The fused affine colour map equals kornia's step functions wherever no step leaves [0, 1]."""
    g = torch.Generator().manual_seed(5)
    x = (torch.rand(64, 6, 12, 12, generator=g) * 0.1 + 0.45).to(device)  # mid-grey: no step clamps
    cfg = AugmentConfig(grey=0.5)
    p = draw_params(64, cfg, g)
    ref, fused = apply_params(x, p, "kornia"), apply_params(x, p, "fused")
    assert bool(p["grey"].any()) and bool(p["hflip"].any())
    torch.testing.assert_close(fused, ref, atol=1e-5, rtol=0)
    # full-range inputs: both stay in [0, 1]; they differ only where the reference clamped in between
    x = torch.rand(64, 6, 12, 12, generator=g).to(device)
    ref, fused = apply_params(x, p, "kornia"), apply_params(x, p, "fused")
    assert 0 <= float(fused.min()) and float(fused.max()) <= 1
    assert float((ref - fused).abs().mean()) < 0.02
    # equal halves stay equal
    same = torch.cat([x[:, :3], x[:, :3]], 1)
    z = apply_params(same, p, "fused")
    torch.testing.assert_close(z[:, :3], z[:, 3:], atol=0, rtol=0)


def test_fused_each_operation_and_hue_fallback():
    x = _x(2)
    n = draw_params(2, NEUTRAL, torch.Generator().manual_seed(0))
    torch.testing.assert_close(apply_params(x, n, "fused"), x, atol=1e-6, rtol=0)
    y = apply_params(x, {**n, "hflip": torch.tensor([True, False]), "vflip": torch.tensor([True, False])}, "fused")
    torch.testing.assert_close(y[0], x[0].flip(-1).flip(-2), atol=1e-6, rtol=0)
    torch.testing.assert_close(y[1], x[1], atol=1e-6, rtol=0)
    y = apply_params(x, {**n, "grey": torch.tensor([True, False])}, "fused")
    assert torch.allclose(y[0, 0], y[0, 2]) and not torch.allclose(y[1, 0], y[1, 1])
    hue = {**n, "hue": torch.tensor([0.1, 0.0])}  # non-linear: the fused path hands over to kornia
    torch.testing.assert_close(apply_params(x, hue, "fused"), apply_params(x, hue, "kornia"), atol=0, rtol=0)
    with pytest.raises(OffroadError, match="impl"):
        apply_params(x, n, "numpy")


def test_quarter_turn_both_halves_and_for_both_impls():
    x = _x(3)
    n = draw_params(3, NEUTRAL, torch.Generator().manual_seed(0))
    assert not n["rot90"].any()  # off by default
    p = {**n, "rot90": torch.tensor([True, False, True])}
    for impl in ("kornia", "fused"):
        y = apply_params(x, p, impl)
        torch.testing.assert_close(y[0], x[0].rot90(1, (-2, -1)), atol=1e-6, rtol=0)  # clip, background alike
        torch.testing.assert_close(y[1], x[1], atol=1e-6, rtol=0)
    with pytest.raises(OffroadError, match="square"):
        apply_params(torch.rand(2, 6, 8, 10), p | {"rot90": torch.tensor([True, False])} | {
            k: v[:2] for k, v in n.items() if k != "rot90"})


def test_quarter_turn_keeps_the_other_draws_and_gives_the_eight_symmetries():
    a = draw_params(4000, AugmentConfig(), torch.Generator().manual_seed(3))
    b = draw_params(4000, AugmentConfig(rot90=0.5), torch.Generator().manual_seed(3))
    assert all(torch.equal(a[k], b[k]) for k in a if k != "rot90")  # a config without it draws as before
    code = b["hflip"].long() * 4 + b["vflip"].long() * 2 + b["rot90"].long()
    assert torch.bincount(code, minlength=8).min() > 4000 / 8 * 0.8  # all 8 elements of the square's group
    with pytest.raises(OffroadError, match="rot90"):
        AugmentConfig(rot90=1.5)


def test_blur_is_kornias_on_the_drawn_samples_only():
    from kornia.filters import gaussian_blur2d
    x = _x(3)
    n = draw_params(3, NEUTRAL, torch.Generator().manual_seed(0))
    assert not n["blur"].any()  # off by default
    p = {**n, "blur": torch.tensor([1.0, 0.0, 0.02])}  # under 0.05 px: left as it is
    for impl in ("kornia", "fused"):
        y = apply_params(x, p, impl)
        torch.testing.assert_close(y[0], gaussian_blur2d(x[:1], (7, 7), torch.tensor([[1.0, 1.0]]))[0], atol=1e-6,
                                   rtol=0)  # clip and background alike
        torch.testing.assert_close(y[1:], x[1:], atol=1e-6, rtol=0)
        assert float((y[0, :, 1:] - y[0, :, :-1]).abs().mean()) < float((x[0, :, 1:] - x[0, :, :-1]).abs().mean())
    a = draw_params(2000, AugmentConfig(), torch.Generator().manual_seed(4))
    b = draw_params(2000, AugmentConfig(rot90=0.5, blur=1.5), torch.Generator().manual_seed(4))
    assert all(torch.equal(a[k], b[k]) for k in a if k not in ("rot90", "blur"))
    assert 0.0 <= float(b["blur"].min()) and float(b["blur"].max()) <= 1.5 and float(b["blur"].mean()) > 0.6
    with pytest.raises(OffroadError, match="blur"):
        AugmentConfig(blur=-1.0)
