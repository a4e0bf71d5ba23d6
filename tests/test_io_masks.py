"""Masks: palette PNGs read as their indices, colour masks through a colour table."""
import numpy as np
import pytest
from PIL import Image

from offroadlib.errors import OffroadError
from offroadlib.io import lookup_colors, read_mask


def _palette_png(path, ids, palette):
    im = Image.fromarray(ids.astype(np.uint8), mode="P")
    im.putpalette(np.asarray(palette, np.uint8).ravel().tolist())
    im.save(path)


def test_palette_mask_reads_indices_not_colours(tmp_path):
    ids = np.array([[0, 1, 2], [2, 1, 8]])
    pal = np.zeros((16, 3), int)
    pal[:9] = [[255, 255, 255], [178, 176, 153], [128, 255, 0], [156, 76, 30], [255, 0, 128], [255, 0, 0],
               [0, 160, 0], [40, 80, 0], [1, 88, 255]]
    _palette_png(tmp_path / "m.png", ids, pal)
    m = read_mask(tmp_path / "m.png")
    assert m.dtype == np.int32 and m.shape == (2, 3)
    assert m.tolist() == ids.tolist()


def test_colour_mask_needs_table_and_maps_exactly(tmp_path):
    rgb = np.array([[[0, 102, 0], [0, 0, 0]], [[0, 0, 0], [0, 102, 0]]], np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    with pytest.raises(OffroadError, match="colour table"):
        read_mask(tmp_path / "c.png")
    m = read_mask(tmp_path / "c.png", colors={0: (0, 0, 0), 3: (0, 102, 0)})
    assert m.tolist() == [[3, 0], [0, 3]]
    with pytest.raises(OffroadError, match=r"RGB\(0, 102, 0\) is not in the colour table"):
        read_mask(tmp_path / "c.png", colors={0: (0, 0, 0)})


def test_grey_and_16bit_masks(tmp_path):
    Image.fromarray(np.array([[3, 4]], np.uint8), mode="L").save(tmp_path / "g.png")
    assert read_mask(tmp_path / "g.png").tolist() == [[3, 4]]
    Image.fromarray(np.array([[300, 7]], np.uint16)).save(tmp_path / "w.png")
    assert read_mask(tmp_path / "w.png").tolist() == [[300, 7]]


def test_lookup_colors_marks_unknown():
    ids, hit = lookup_colors(np.array([[[1, 2, 3], [9, 9, 9]]], np.uint8), np.array([[1, 2, 3]]), np.array([5]))
    assert ids.tolist() == [[5, -1]] and hit.tolist() == [[True, False]]


def test_read_png_fast_equals_pil(tmp_path):
    """8-bit RGB PNGs decode through kornia-rs to PIL's pixels; every other file gives None (the
    caller falls back to read_image), and so does a truncated one."""
    from pathlib import Path

    from PIL import Image

    from offroadlib.io import png_rgb8, read_image, read_png_fast

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    cases = {"rgb.png": Image.fromarray(rgb), "grey.png": Image.fromarray(rgb[..., 0]),
             "rgba.png": Image.fromarray(np.dstack([rgb, rgb[..., :1]])), "pal.png": Image.fromarray(rgb).quantize(16)}
    for name, im in cases.items():
        im.save(tmp_path / name)
        fast = read_png_fast(tmp_path / name)
        assert png_rgb8(Path(tmp_path / name)) == (name == "rgb.png") and (fast is not None) == (name == "rgb.png")
        if fast is not None:
            assert np.array_equal(fast, np.asarray(Image.open(tmp_path / name).convert("RGB")))
            assert fast.flags.owndata and fast.flags.c_contiguous
    (tmp_path / "rgb.png").write_bytes((tmp_path / "rgb.png").read_bytes()[:200])
    assert read_png_fast(tmp_path / "rgb.png") is None
    with pytest.raises(OffroadError, match="cannot decode image"):
        read_image(tmp_path / "rgb.png")
