"""RUGD adapter: exact colour lookup, sequences and splits, errors, the shared sample."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from skimage import io as skio

from offroadlib.data.adapters.rugd import colors_to_ids, import_rugd, read_colormap, sequence_of
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.records import ClassInfo

from conftest import shared_data

CMAP = "0 void 0 0 0\n1 dirt 108 64 20\n3 grass 0 102 0\n4 tree 0 255 0\n7 sky 0 0 255\n"
PAL = {0: (0, 0, 0), 1: (108, 64, 20), 3: (0, 102, 0), 4: (0, 255, 0), 7: (0, 0, 255)}


def _fake_rugd(root: Path, bad_colour: bool = False) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    (root / "RUGD_annotation-colormap.txt").parent.mkdir(parents=True, exist_ok=True)
    (root / "RUGD_annotation-colormap.txt").write_text(CMAP)
    ids = {}
    for stem in ("trail-3_00001", "trail-3_00101", "park-2_00001"):
        write_png(root / "images" / f"{stem}.png", rng.integers(0, 255, (6, 8, 3), dtype=np.uint8))
        m = rng.choice(list(PAL), (6, 8))
        rgb = np.array([PAL[int(v)] for v in m.ravel()], np.uint8).reshape(6, 8, 3)
        if bad_colour and stem == "park-2_00001":
            rgb[0, 0] = (1, 2, 3)
            rgb[1, 1] = (1, 2, 3)
        write_png(root / "annotations" / f"{stem}.png", rgb)
        ids[stem] = m
    return ids


def test_colors_to_ids_exact_and_reports_unknown():
    cls = [ClassInfo(id=i, name=f"c{i}", color=c) for i, c in PAL.items()]
    rgb = np.array([[[0, 102, 0], [0, 102, 1]], [[108, 64, 20], [0, 102, 1]]], np.uint8)
    ids, unknown = colors_to_ids(rgb, cls)
    assert ids.tolist() == [[3, -1], [1, -1]]
    assert unknown == {(0, 102, 1): 2}  # a neighbour of grass is NOT mapped to grass


def test_sequence_of():
    assert sequence_of("trail-11_02001") == "trail-11"
    assert sequence_of("trail_00001") == "trail"
    assert sequence_of("village") == "village"


def test_import_tiny_rugd_with_split_and_test_sequences(tmp_path: Path):
    ids = _fake_rugd(tmp_path / "rugd")
    (tmp_path / "split.csv").write_text("file,sequence,split\ntrail-3_00001.png,trail-3,train\n"
                                        "trail-3_00101.png,trail-3,train\npark-2_00001.png,park-2,test\n")
    m = import_rugd(tmp_path / "rugd", tmp_path / "out" / "r.yaml", split=tmp_path / "split.csv")
    assert {f.id: (f.sequence, f.split) for f in m.frames} == {
        "park-2_00001": ("park-2", "test"), "trail-3_00001": ("trail-3", "train"), "trail-3_00101": ("trail-3", "train")}
    assert m.calibration.image_size == (8, 6) and m.ignore_ids == [0]
    assert [c.id for c in m.classes] == [0, 1, 3, 4, 7]
    for f in m.frames:
        np.testing.assert_array_equal(m.load_mask(f), ids[f.id])
        assert f.image.startswith("r/images/")
    m2 = import_rugd(tmp_path / "rugd", tmp_path / "out2", test_sequences=("trail-3",))
    assert m2.path.name == "manifest.yaml"
    assert sorted(f.split for f in m2.frames) == ["test", "test", "train"]


def test_split_by_frame_within_a_sequence_is_refused(tmp_path: Path):
    _fake_rugd(tmp_path / "rugd")
    (tmp_path / "split.csv").write_text("file,split\ntrail-3_00001.png,train\ntrail-3_00101.png,test\n")
    with pytest.raises(OffroadError, match=r"trail-3.*both train and test"):
        import_rugd(tmp_path / "rugd", tmp_path / "r.yaml", split=tmp_path / "split.csv")
    assert not (tmp_path / "r.yaml").exists() and not (tmp_path / "r").exists()
    (tmp_path / "split.csv").write_text("file,split\ntrail-3_00001.png,maybe\n")
    with pytest.raises(OffroadError, match=r"split.csv: line 2, field 'split': unknown split value 'maybe'"):
        import_rugd(tmp_path / "rugd", tmp_path / "r.yaml", split=tmp_path / "split.csv")


def test_unknown_colour_is_an_error_and_nothing_is_written(tmp_path: Path):
    _fake_rugd(tmp_path / "rugd", bad_colour=True)
    with pytest.raises(OffroadError) as e:
        import_rugd(tmp_path / "rugd", tmp_path / "o" / "r.yaml")
    msg = str(e.value)
    assert "park-2_00001.png" in msg and "RGB(1, 2, 3) x2" in msg and "colormap" in msg
    assert not (tmp_path / "o" / "r.yaml").exists()
    assert [p.name for p in (tmp_path / "o").iterdir()] == []  # staging folder removed


def test_shared_rugd_sample_imports_and_validates(tmp_path: Path, capsys):
    root = shared_data("rugd_dev")
    out = tmp_path / "r.yaml"
    assert main(["import", "rugd", "--root", str(root), "--out", str(out), "--split", str(root / "split.csv")]) == 0
    assert main(["validate", str(out), "--images"]) == 0
    assert "frames     18 (train: 18)" in capsys.readouterr().out
    from offroadlib.data.manifest import load_manifest

    m = load_manifest(out)
    assert len({f.sequence for f in m.frames}) == 12
    classes = read_colormap(root / "RUGD_annotation-colormap.txt")
    pal = np.zeros((256, 3), np.uint8)
    pal[[c.id for c in classes]] = [c.color for c in classes]
    present = set()
    for f in m.frames[:4]:  # colour -> id -> colour reproduces the annotation exactly
        ids = m.load_mask(f)
        rgb = skio.imread(root / "annotations" / Path(f.image).name)[..., :3]
        np.testing.assert_array_equal(pal[ids], rgb)
        present |= set(np.unique(ids).tolist())
    assert 4 in present  # tree is in every frame
