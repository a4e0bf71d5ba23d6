"""EXIF orientation (offroadlib.orientation): a sideways-stored photo is read, sized, imported, annotated and segmented
upright, as viewers and LabelMe show it; a PNG is read as stored (the fast PNG decoder must agree)."""
from __future__ import annotations

import json
import types

import numpy as np
import pytest
from PIL import Image

from offroadlib.data.adapters._common import image_size
from offroadlib.data.adapters.ros_msgs import decode_image
from offroadlib.io import read_image
from offroadlib.orientation import ORIENTATION_TAG, exif_orientation, read_upright

# what each orientation's stored pixels must be turned by to stand upright (EXIF 2.32, Table 6; numpy on (H, W, 3))
UPRIGHT = {1: lambda a: a, 2: lambda a: a[:, ::-1], 3: lambda a: a[::-1, ::-1], 4: lambda a: a[::-1],
           5: lambda a: a.transpose(1, 0, 2), 6: lambda a: np.rot90(a, -1), 7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),
           8: lambda a: np.rot90(a, 1)}


def _stored(h: int = 24, w: int = 40) -> np.ndarray:
    """Blocky pixels (so JPEG keeps them near exact) that differ under every flip and turn."""
    a = np.zeros((h, w, 3), np.uint8)
    a[: h // 2, : w // 4] = (250, 0, 0)
    a[h // 2:, w // 2:] = (0, 250, 0)
    a[: h // 3, -w // 5:] = (0, 0, 250)
    return a


def _save(path, a: np.ndarray, orientation: int, fmt: str = "JPEG") -> None:
    im = Image.fromarray(a)
    ex = im.getexif()
    ex[ORIENTATION_TAG] = orientation
    im.save(path, fmt, exif=ex, **({"quality": 100, "subsampling": 0} if fmt == "JPEG" else {}))


@pytest.mark.parametrize("o", range(1, 9))
def test_every_orientation_is_read_upright(tmp_path, o):
    a = _stored()
    p = tmp_path / f"o{o}.jpg"
    _save(p, a, o)
    img = read_image(p)
    want = UPRIGHT[o](a)
    assert img.shape == want.shape
    assert np.abs(img.astype(int) - want.astype(int)).max() < 12  # JPEG at quality 100 on flat blocks
    assert image_size(p) == (want.shape[1], want.shape[0])


def test_png_is_read_as_stored_and_tiff_is_turned(tmp_path):
    a = _stored()
    _save(tmp_path / "a.png", a, 6, "PNG")
    with Image.open(tmp_path / "a.png") as im:
        assert im.getexif().get(ORIENTATION_TAG) == 6  # the tag is there, and ignored on purpose
        assert exif_orientation(im) == 1
    assert np.array_equal(read_image(tmp_path / "a.png"), a)
    assert image_size(tmp_path / "a.png") == (40, 24)
    assert read_upright(tmp_path / "a.png") is None
    _save(tmp_path / "a.tif", a, 6, "TIFF")
    assert np.array_equal(read_image(tmp_path / "a.tif"), np.rot90(a, -1))


def test_a_malformed_or_missing_tag_reads_as_upright(tmp_path):
    a = _stored()
    _save(tmp_path / "bad.jpg", a, 42)
    Image.fromarray(a).save(tmp_path / "none.jpg", quality=100, subsampling=0)
    for name in ("bad.jpg", "none.jpg"):
        assert read_image(tmp_path / name).shape == a.shape
        assert read_upright(tmp_path / name) is None


def test_compressed_ros_image_is_turned_like_the_stored_file(tmp_path):
    a = _stored()
    _save(tmp_path / "c.jpg", a, 8)
    msg = types.SimpleNamespace(format="jpeg", data=np.frombuffer((tmp_path / "c.jpg").read_bytes(), np.uint8))
    assert np.array_equal(decode_image(msg), read_image(tmp_path / "c.jpg"))


def test_folder_import_labelme_and_segment_reader_agree_on_a_turned_photo(tmp_path):
    from offroadlib.cli import main
    from offroadlib.data.manifest import load_manifest
    from offroadlib.inference.segment_drive import _load

    root = tmp_path / "drive"
    (root / "images").mkdir(parents=True)
    a = _stored(48, 80)  # stored 80x48, upright 48x80
    _save(root / "images" / "phone.jpg", a, 6)
    Image.fromarray(np.ascontiguousarray(np.rot90(a, -1))).save(root / "images" / "upright.jpg", quality=100)
    b = _stored(80, 48)  # stored upside down at the upright size: the segment reader's Pillow path must not take it
    _save(root / "images" / "upside.jpg", b, 3)
    man = tmp_path / "work" / "drive.yaml"
    assert main(["import", "folder", "--root", str(root), "--out", str(man)]) == 0
    m = load_manifest(man)
    assert m.calibration.image_size == (48, 80)
    f = next(fr for fr in m.frames if fr.source.endswith("phone.jpg"))
    img = m.load_image(f)
    assert img.shape == (80, 48, 3) and np.array_equal(_load(m, f), img)
    f3 = next(fr for fr in m.frames if fr.source.endswith("upside.jpg"))
    assert np.array_equal(_load(m, f3), m.load_image(f3))
    assert np.abs(_load(m, f3).astype(int) - b[::-1, ::-1].astype(int)).max() < 12
    # LabelMe shows the photo upright and writes the upright size: the box lands where it was drawn
    lm = tmp_path / "labelme"
    lm.mkdir()
    shapes = [{"label": lab, "shape_type": "rectangle", "points": pts} for lab, pts in
              (("red", [[30, 2], [46, 18]]), ("green", [[2, 44], [20, 76]]))]
    (lm / "phone.json").write_text(json.dumps({"imagePath": "../drive/images/phone.jpg", "imageWidth": 48,
                                               "imageHeight": 80, "shapes": shapes}))
    out = tmp_path / "work" / "anchored.yaml"
    assert main(["anchors", "import", "labelme", "--manifest", str(man), "--input", str(lm), "--out", str(out)]) == 0
    ma = load_manifest(out)
    fa = next(fr for fr in ma.frames if fr.anchors)
    up = ma.load_image(fa)
    seen = {}
    for anc in fa.anchors:  # the red box was drawn at the top right (x 30-46), the green one at the bottom left
        x, y, w, h = (int(round(v)) for v in anc.box)
        seen["red" if x >= 24 else "green"] = int(np.argmax(up[y:y + h, x:x + w].reshape(-1, 3).mean(0)))
    assert seen == {"red": 0, "green": 1}
