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
