"""Folder adapter: plain images (+ masks by stem), one size, no calibration."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.folder import import_folder
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png

from conftest import shared_data


def _imgs(root: Path, names, size=(6, 8)):
    rng = np.random.default_rng(0)
    for n in names:
        write_png(root / n, rng.integers(0, 255, (*size, 3), dtype=np.uint8))


def test_folder_with_masks_and_sequences(tmp_path: Path):
    _imgs(tmp_path / "in", ["a.png", "run1/b.png", "run1/c.png"])
    write_png(tmp_path / "masks" / "b.png", np.full((6, 8), 3, np.uint8))
    m = import_folder(tmp_path / "in", tmp_path / "out.yaml", masks=tmp_path / "masks", test_sequences=("run1",))
    assert [(f.id, f.sequence, f.split, f.mask is not None) for f in m.frames] == [
        ("a", None, "train", False), ("run1__b", "run1", "test", True), ("run1__c", "run1", "test", False)]
    assert m.calibration.image_size == (8, 6) and m.calibration.K is None
    assert (m.load_mask(m.frames[1]) == 3).all()


def test_folder_errors(tmp_path: Path):
    _imgs(tmp_path / "in", ["a.png"])
    _imgs(tmp_path / "in", ["b.png"], size=(7, 8))
    with pytest.raises(OffroadError, match=r"one size; most are 8x6, these differ: b.png \(8x7\)|one size.*a.png"):
        import_folder(tmp_path / "in", tmp_path / "o.yaml")
    _imgs(tmp_path / "in2", ["a.png"])
    write_png(tmp_path / "m" / "zz.png", np.zeros((6, 8), np.uint8))
    with pytest.raises(OffroadError, match=r"masks without an image: \['zz'\]"):
        import_folder(tmp_path / "in2", tmp_path / "o.yaml", masks=tmp_path / "m")
    (tmp_path / "m" / "zz.png").unlink()
    write_png(tmp_path / "m" / "a.png", np.zeros((6, 8, 3), np.uint8))
    with pytest.raises(OffroadError, match=r"a.png: mask has shape \(6, 8, 3\)"):
        import_folder(tmp_path / "in2", tmp_path / "o.yaml", masks=tmp_path / "m")
    with pytest.raises(OffroadError, match="no images"):
        import_folder(tmp_path / "m", tmp_path / "o.yaml", pattern="*.jpg")
    assert not (tmp_path / "o.yaml").exists()


def test_shared_tartandrive_images_by_pattern(tmp_path: Path):
    root = shared_data("tartandrive2_dev")
    out = tmp_path / "t.yaml"
    assert main(["import", "folder", "--root", str(root), "--pattern", "*/image_left_color/*.png", "--out", str(out)]) == 0
    assert main(["validate", str(out)]) == 0
    assert main(["import", "folder", "--root", str(root), "--out", str(tmp_path / "bad.yaml")]) == 1  # mixed sizes


def test_out_never_replaces_a_folder_it_did_not_write(tmp_path: Path):
    _imgs(tmp_path / "data", ["a.png"])
    with pytest.raises(OffroadError, match=r"data: field '--out': exists and was not written by an offroadlib import"):
        import_folder(tmp_path / "data", tmp_path / "data.yaml")  # data folder would be the dataset itself
    with pytest.raises(OffroadError, match="not written by an offroadlib import"):
        import_folder(tmp_path / "data", tmp_path / "data")
    assert (tmp_path / "data" / "a.png").is_file() and not (tmp_path / "data.yaml").exists()
    m = import_folder(tmp_path / "data", tmp_path / "o.yaml")
    m = import_folder(tmp_path / "data", tmp_path / "o.yaml")  # re-import replaces its own output
    assert m.frames[0].image == "o/images/a.png"
    m = import_folder(tmp_path / "data", tmp_path / "odir")
    m = import_folder(tmp_path / "data", tmp_path / "odir")
    assert m.path == tmp_path / "odir" / "manifest.yaml"


def test_hard_link_or_copy(tmp_path: Path):
    import os

    _imgs(tmp_path / "data", ["a.png"])
    m = import_folder(tmp_path / "data", tmp_path / "l.yaml")
    linked = os.stat(m.resolve(m.frames[0].image)).st_ino == os.stat(tmp_path / "data" / "a.png").st_ino
    m = import_folder(tmp_path / "data", tmp_path / "c.yaml", link=False)
    assert os.stat(m.resolve(m.frames[0].image)).st_ino != os.stat(tmp_path / "data" / "a.png").st_ino
    assert linked or os.stat(tmp_path).st_dev != os.stat(tmp_path / "data").st_dev


def _png16(path: Path, a: np.ndarray) -> Path:
    """A 16-bit PNG of ``a`` ``(H, W, 3)`` or ``(H, W)`` uint16, written by hand (Pillow cannot write 16-bit RGB)."""
    import struct
    import zlib

    h, w = a.shape[:2]
    colour = 2 if a.ndim == 3 else 0
    raw = b"".join(b"\x00" + a[i].astype(">u2").tobytes() for i in range(h))

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, colour, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("colour", [True, False])
def test_twelve_bit_data_in_16_bit_pngs(tmp_path: Path, capsys, colour: bool):
    """12-bit sensor data stored in 16-bit PNGs (colour and grey): read by their top byte they are nearly black,
    and the import says so; with --bit-depth 12 each frame is the data's top 8 of 12 bits."""
    from offroadlib.cli import main
    from offroadlib.data.manifest import load_manifest

    rng = np.random.default_rng(0)
    shape = (24, 32, 3) if colour else (24, 32)
    data = {n: rng.integers(0, 4096, shape).astype(np.uint16) for n in ("a", "b")}
    for n, a in data.items():
        _png16(tmp_path / "in" / f"{n}.png", a)
    assert main(["import", "folder", "--root", str(tmp_path / "in"), "--out", str(tmp_path / "dark.yaml")]) == 0
    said = capsys.readouterr().out
    assert "note: the 16-bit images hold values up to 409" in said and "--bit-depth 12" in said, said
    assert main(["import", "folder", "--root", str(tmp_path / "in"), "--out", str(tmp_path / "m.yaml"),
                 "--bit-depth", "12"]) == 0
    assert "note" not in capsys.readouterr().out
    dark, m = load_manifest(tmp_path / "dark.yaml"), load_manifest(tmp_path / "m.yaml")
    for f, d in zip(m.frames, dark.frames):
        a = data[f.id]
        want = (a >> 4).astype(np.uint8)
        got = m.load_image(f)
        assert np.array_equal(got if colour else got[..., 0], want)
        assert dark.load_image(d).max() <= 15
    assert main(["import", "folder", "--root", str(tmp_path / "in"), "--out", str(tmp_path / "x.yaml"),
                 "--bit-depth", "10"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a.png" in err and "exceeds the 10-bit range" in err, err
    assert not (tmp_path / "x.yaml").exists()


def test_bit_depth_refuses_8_bit_images_and_other_importers(tmp_path: Path, capsys):
    from offroadlib.cli import main
    from offroadlib.io import write_png

    write_png(tmp_path / "in" / "a.png", np.zeros((4, 6, 3), np.uint8))
    assert main(["import", "folder", "--root", str(tmp_path / "in"), "--out", str(tmp_path / "m.yaml"),
                 "--bit-depth", "12"]) == 1
    err = capsys.readouterr().err
    assert "a.png" in err and "field '--bit-depth'" in err and "uint8" in err, err
    assert main(["import", "folder", "--root", str(tmp_path / "in"), "--out", str(tmp_path / "m.yaml"),
                 "--bit-depth", "20"]) == 1
    assert "must be 9-16" in capsys.readouterr().err
    assert main(["import", "rugd", "--root", str(tmp_path), "--out", str(tmp_path / "r.yaml"), "--bit-depth", "12"]) == 1
    assert "not 'rugd'" in capsys.readouterr().err
