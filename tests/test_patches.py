"""Patch geometry: exact crops, background = 2x2-averaged window, reflection at borders, routing, errors."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from offroadlib.errors import OffroadError
from offroadlib.method.patches import box_centers, compose, crop_and_resize, to_image_tensor

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def _img(b=2, h=40, w=50, seed=0):
    return torch.rand(b, 3, h, w, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("device", DEVICES)
def test_crop_at_box_centre_is_exact(device):
    img = _img().to(device)
    boxes = np.array([[5, 7, 8, 8], [30, 20, 8, 8], [0, 0, 8, 8]])
    c = torch.from_numpy(box_centers(boxes))
    x = crop_and_resize(img, c, torch.tensor([0, 1, 1]), 8, 8)
    assert x.device.type == device and x.shape == (3, 3, 8, 8)
    torch.testing.assert_close(x[0], img[0, :, 7:15, 5:13], atol=1e-5, rtol=0)
    torch.testing.assert_close(x[1], img[1, :, 20:28, 30:38], atol=1e-5, rtol=0)
    torch.testing.assert_close(x[2], img[1, :, 0:8, 0:8], atol=1e-5, rtol=0)


def test_background_is_centred_and_downsampled():
    img = _img(1)
    c = torch.tensor([[20.5, 15.5]])  # a 4-px clip covers columns 19..22, rows 14..17
    x = compose(img, c, torch.tensor([0]), 4, 2.0, 4)
    assert x.shape == (1, 6, 4, 4)
    torch.testing.assert_close(x[0, :3], img[0, :, 14:18, 19:23], atol=1e-5, rtol=0)
    # 8-px background (columns 17..24) at 4 px: bilinear at 2x2 block centres = 2x2 means
    want = F.avg_pool2d(img[:, :, 12:20, 17:25], 2)[0]
    torch.testing.assert_close(x[0, 3:], want, atol=1e-5, rtol=0)


def test_windows_leaving_the_image_are_mirrored():
    img = _img(1, 12, 12)
    x = crop_and_resize(img, torch.tensor([[-0.5, 1.5]]), torch.tensor([0]), 4, 4)  # columns -2..1, rows 0..3
    pad = np.pad(img[0].numpy(), ((0, 0), (0, 0), (2, 0)), mode="symmetric")  # mirror about the border
    np.testing.assert_allclose(x[0].numpy(), pad[:, 0:4, 0:4], atol=1e-5)
    big = compose(img, torch.tensor([[0.0, 11.0]]), torch.tensor([0]), 10, 5.0, 16)  # 50 px window on 12 px
    assert torch.isfinite(big).all() and big.min() >= 0 and big.max() <= 1


def test_list_of_images_and_routing():
    a, b = _img(1, 30, 40, 1)[0], _img(1, 20, 25, 2)[0]
    c = torch.tensor([[10.0, 10.0], [5.0, 6.0], [12.0, 3.0]])
    idx = torch.tensor([1, 0, 1])
    x = compose([a, b], c, idx, 6, 3.0, 12)
    torch.testing.assert_close(x[0], compose(b[None], c[:1], torch.tensor([0]), 6, 3.0, 12)[0])
    torch.testing.assert_close(x[1], compose(a[None], c[1:2], torch.tensor([0]), 6, 3.0, 12)[0])


def test_shapes_zero_one_and_no_background():
    img = _img(1)
    assert compose(img, torch.zeros(0, 2), torch.zeros(0, dtype=torch.long), 8, 4.0, 16).shape == (0, 6, 16, 16)
    assert compose(img, torch.zeros(1, 2), torch.zeros(1, dtype=torch.long), 8, None, 16).shape == (1, 3, 16, 16)


def test_errors():
    img = _img(1)
    c, i = torch.zeros(2, 2), torch.zeros(2, dtype=torch.long)
    with pytest.raises(OffroadError, match="bg_scale"):
        compose(img, c, i, 8, 0.5, 16)
    with pytest.raises(OffroadError, match="batch_idx must lie"):
        compose(img, c, torch.tensor([0, 1]), 8, None, 16)
    with pytest.raises(OffroadError, match="size"):
        compose(img, c, i, 0, None, 16)
    with pytest.raises(ValueError, match="centers: expected shape"):
        compose(img, torch.zeros(2, 3), i, 8, None, 16)
    with pytest.raises(ValueError, match="images: expected shape"):
        compose(torch.zeros(1, 4, 8, 8), c, i, 8, None, 16)


def test_to_image_tensor():
    a = (np.arange(2 * 3 * 3) % 256).astype(np.uint8).reshape(2, 3, 3)
    t = to_image_tensor(a)
    assert t.shape == (3, 2, 3) and t.dtype == torch.float32
    assert float(t[2, 1, 0]) == pytest.approx(a[1, 0, 2] / 255)
    torch.testing.assert_close(to_image_tensor(torch.from_numpy(a).permute(2, 0, 1)), t)


def _grid_centres(n, size, out_size, w, h, gen):
    """Random centres on the resized grid of window side ``size`` (where ScaledFrames is exact)."""
    import math

    r = out_size / size
    pad = math.ceil(size) + 1
    lo_x, hi_x = -size / 2 + 1, w - 1 + size / 2 - 1
    lo_y, hi_y = -size / 2 + 1, h - 1 + size / 2 - 1
    u = torch.rand(n, 2, generator=gen) * torch.tensor([hi_x - lo_x, hi_y - lo_y]) + torch.tensor([lo_x, lo_y])
    k = torch.round(r * (u + pad + 0.5) - out_size / 2)
    return (k + out_size / 2) / r - pad - 0.5


@pytest.mark.parametrize("size,out", [(8.0, 16), (32.0, 16), (12.0, 12), (6.0, 21)])
def test_scaled_frames_equal_compose_on_their_grid(size, out):
    from offroadlib.method.patches import ScaledFrames

    g = torch.Generator().manual_seed(0)
    ims = [torch.rand(3, 30, 40, generator=g), torch.rand(3, 25, 33, generator=g)]  # sizes differ
    sf = ScaledFrames(ims, [size], out)
    c = _grid_centres(50, size, out, 33, 25, g)  # inside both frames, or up to size/2 outside
    b = torch.randint(0, 2, (50,), generator=g)
    torch.testing.assert_close(sf.crop(c, b, size), crop_and_resize(ims, c, b, size, out), atol=2e-5, rtol=0)


def test_scaled_frames_move_centres_by_at_most_half_a_resized_pixel():
    from offroadlib.method.patches import ScaledFrames

    g = torch.Generator().manual_seed(1)
    img = torch.rand(1, 3, 40, 50, generator=g)
    sf = ScaledFrames(img, [8.0, 32.0], 16)
    c = torch.rand(200, 2, generator=g) * torch.tensor([49.0, 39.0])
    b = torch.zeros(200, dtype=torch.long)
    for size in (8.0, 32.0):
        got = sf.crop(c, b, size)
        r, pad = 16 / size, int(np.ceil(size)) + 1
        moved = (torch.round(r * (c + pad + 0.5) - 8) + 8) / r - pad - 0.5
        assert float((moved - c).abs().max()) <= size / 32 + 1e-5
        torch.testing.assert_close(got, crop_and_resize(img, moved, b, size, 16), atol=2e-5, rtol=0)
    x = sf.compose(c, b, 8.0, 4.0)
    assert x.shape == (200, 6, 16, 16) and x.is_contiguous()


def test_scaled_frames_errors():
    from offroadlib.method.patches import ScaledFrames

    img = torch.rand(1, 3, 20, 20)
    sf = ScaledFrames(img, [8.0], 16)
    with pytest.raises(OffroadError, match="not prepared"):
        sf.crop(torch.zeros(1, 2), torch.zeros(1, dtype=torch.long), 9.0)
    with pytest.raises(OffroadError, match="batch_idx"):
        sf.crop(torch.zeros(1, 2), torch.ones(1, dtype=torch.long), 8.0)
    with pytest.raises(OffroadError, match="GiB"):
        ScaledFrames(img, [8.0], 16, max_bytes=1000)
    assert not ScaledFrames.fits(img, [8.0], 16, max_bytes=1000) and ScaledFrames.fits(img, [8.0], 16)
