"""YCOR importer: palette masks as ids, groups as sequences, splits by group."""
import csv

import numpy as np
import pytest
from PIL import Image

from offroadlib.data.adapters.groups import grouped_manifest
from offroadlib.data.adapters.ycor import import_ycor, split_groups
from offroadlib.errors import OffroadError

CLASSES = [(0, "void", 255, 255, 255), (1, "smooth trail", 178, 176, 153), (2, "traversable grass", 128, 255, 0),
           (7, "high vegetation", 40, 80, 0), (8, "sky", 1, 88, 255)]


def _fixture(root, n=6):
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    with open(root / "classes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "name", "r", "g", "b"])
        w.writerows(CLASSES)
    rows = []
    rng = np.random.default_rng(0)
    for i in range(n):
        stem = f"{i:04d}"
        Image.fromarray(rng.integers(0, 255, (12, 16, 3), dtype=np.uint8)).save(root / "images" / f"{stem}.jpg")
        ids = np.full((12, 16), 2, np.uint8)
        ids[:3] = 8
        ids[8:, :8] = 1
        ids[-1] = 0
        im = Image.fromarray(ids, mode="P")
        pal = np.zeros((16, 3), np.uint8)
        for c in CLASSES:
            pal[c[0]] = c[2:]
        im.putpalette(pal.ravel().tolist())
        im.save(root / "masks" / f"{stem}.png")
        rows.append([stem, f"images/{stem}.jpg", f"masks/{stem}.png", i // 2])
    with open(root / "split.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "image", "mask", "group"])
        w.writerows(rows)


def test_import_ycor_fixture(tmp_path):
    _fixture(tmp_path / "y")
    m = import_ycor(tmp_path / "y", tmp_path / "out" / "y.yaml", val_fraction=0.34, test_fraction=0.34, seed=1)
    assert len(m.frames) == 6 and m.calibration.image_size == (16, 12)
    assert m.ignore_ids == [0]
    by_group = {}
    for f in m.frames:
        by_group.setdefault(f.sequence, set()).add(f.split)
    assert all(len(v) == 1 for v in by_group.values()), "a group must not straddle splits"
    assert sorted(s for v in by_group.values() for s in v) == ["test", "train", "val"]
    mask = m.load_mask(m.frames[0])
    assert set(np.unique(mask).tolist()) == {0, 1, 2, 8}
    g = grouped_manifest(m, None, tmp_path / "out" / "g.yaml")
    gm = g.load_mask(g.frames[0])
    assert set(np.unique(gm).tolist()) == {0, 2, 255}  # smooth surface, grass, ignored (void + sky)


def test_split_groups_deterministic_and_refuses_bad_fractions():
    a = split_groups([str(i) for i in range(10)], 0.2, 0.3, seed=3)
    assert a == split_groups([str(i) for i in range(10)], 0.2, 0.3, seed=3)
    assert sorted(a.values()).count("test") == 3 and sorted(a.values()).count("val") == 2
    with pytest.raises(OffroadError):
        split_groups(["a", "b"], 0.6, 0.5)


def test_import_ycor_refuses_missing_images(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(OffroadError, match="no images"):
        import_ycor(tmp_path / "empty", tmp_path / "o.yaml")


def test_import_ycor_shared_data(tmp_path, shared):
    root = shared("ycor_dev")
    m = import_ycor(root, tmp_path / "ycor.yaml")
    assert len(m.frames) == 120 and len({f.sequence for f in m.frames}) == 120
    counts = {s: sum(f.split == s for f in m.frames) for s in ("train", "val", "test")}
    assert counts == {"train": 72, "val": 24, "test": 24}
    mask = m.load_mask(m.frames[0])
    assert mask.shape == (544, 1024) and mask.max() <= 8 and mask.min() >= 0
