"""Annotation files as people make them: polygons -> boxes inside, clipping reported, original file
names matched after ``import folder``, colour masks through a table."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters._regions import polygon_boxes, rasterize_polygons
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import load_manifest

W, H = 128, 96


def _folder(tmp: Path) -> Path:
    """``drive/images/{a,b}.png`` imported from ``drive`` (frames ``images__a``, ``images__b``)."""
    rng = np.random.default_rng(0)
    for n in ("a", "b"):
        write_png(tmp / "drive" / "images" / f"{n}.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
    assert main(["import", "folder", "--root", str(tmp / "drive"), "--out", str(tmp / "out" / "m.yaml")]) == 0
    return tmp / "out" / "m.yaml"


def _labelme(path: Path, image: str, shapes: list) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"imagePath": image, "imageWidth": W, "imageHeight": H, "shapes": shapes}))
    return path


def test_polygon_boxes_lie_inside_with_purity():
    tri = np.array([[0, 95], [127, 95], [64, 20]], float)
    sq = np.array([[0, 0], [30, 0], [30, 30], [0, 30]], float)
    region = rasterize_polygons([tri, sq], (W, H))
    boxes = polygon_boxes([tri, sq], (W, H), box_size=12, per_polygon=5, purity=0.9, seed=1)
    assert [len(b) for b in boxes] == [5, 5]
    for k, bs in enumerate(boxes):
        for x, y, w, h in bs.astype(int):
            assert (region[y:y + h, x:x + w] == k).mean() >= 0.9
    again = polygon_boxes([tri, sq], (W, H), box_size=12, per_polygon=5, purity=0.9, seed=1)
    assert all(np.array_equal(a, b) for a, b in zip(boxes, again))  # seeded
    assert len(polygon_boxes([np.array([[0, 0], [5, 0], [5, 5]], float)], (W, H), 12)[0]) == 0  # too small


def test_folder_renames_but_labelme_on_the_original_folder_matches(tmp_path: Path, capsys):
    m = _folder(tmp_path)
    man = load_manifest(m)
    assert [f.id for f in man.frames] == ["images__a", "images__b"]
    assert [f.source for f in man.frames] == ["images/a.png", "images/b.png"]
    lm = tmp_path / "drive" / "labelme"
    _labelme(lm / "a.json", "../images/a.png", [
        {"label": "grass", "shape_type": "polygon", "points": [[0, 95], [127, 95], [127, 60], [0, 60]]},
        {"label": "road", "shape_type": "rectangle", "points": [[100, 10], [140, 40]]},   # past the right edge
        {"label": "bush", "shape_type": "point", "points": [[300, 10]]},                 # outside: skipped
        {"label": "edge", "shape_type": "line", "points": [[0, 0], [10, 10]]}])          # no region: skipped
    _labelme(lm / "b.json", "b.png", [
        {"label": "tree", "shape_type": "polygon", "points": [[-40, -10], [60, -10], [60, 50], [-40, 50]]},
        {"label": "dirt", "points": [[60, 60], [127, 60], [127, 95], [60, 95]]}])         # no shape_type = polygon
    out = m.with_name("anchored.yaml")
    assert main(["anchors", "import", "labelme", "--manifest", str(m), "--input", str(lm), "--out", str(out),
                 "--box-size", "12", "--per-polygon", "3"]) == 0
    text = capsys.readouterr().out
    assert "clipped at the image edge" in text and "skipped" in text and "placed inside polygons" in text
    a, b = load_manifest(out).frames
    assert len(a.anchors) == 3 + 1 and len(b.anchors) == 3 + 3
    np.testing.assert_allclose(a.anchor_boxes()[0], [100, 10, 28, 30])  # clipped at x = 128 (polygon boxes follow)
    summ = json.loads(out.with_name("anchored.import_summary.json").read_text())
    assert summ["boxes"] == 10 and summ["polygon_boxes"] == 9 and len(summ["clipped"]) == 2
    assert len(summ["skipped"]) == 2 and any("line" in s for s in summ["skipped"])
    assert all(x >= 0 and y >= 0 and x + w <= W and y + h <= H for x, y, w, h in b.anchor_boxes())


def test_coco_and_cvat_polygons(tmp_path: Path, capsys):
    m = _folder(tmp_path)
    coco = {"images": [{"id": 1, "file_name": "images/a.png", "width": W, "height": H}],
            "categories": [{"id": 1, "name": "grass"}, {"id": 2, "name": "road"}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 50, 128, 46],
                             "segmentation": [[0, 95, 127, 95, 127, 50, 0, 50]]},
                            {"id": 2, "image_id": 1, "category_id": 2, "bbox": [0, 0, 40, 40]},
                            {"id": 3, "image_id": 1, "category_id": 2, "bbox": [0, 0, 1, 1],
                             "segmentation": {"counts": [1, 2], "size": [H, W]}}]}
    (tmp_path / "c.json").write_text(json.dumps(coco))
    out = m.with_name("c.yaml")
    assert main(["anchors", "import", "coco", "--manifest", str(m), "--input", str(tmp_path / "c.json"),
                 "--out", str(out), "--box-size", "12"]) == 0
    assert "RLE" in capsys.readouterr().out
    f = load_manifest(out).frame("images__a")
    assert len(f.anchors) == 4 + 1 and len(set(f.anchor_labels().tolist())) == 2
    cvat = (f'<annotations><image id="0" name="b.png" width="{W}" height="{H}">'
            '<polygon label="mud" points="0,95;127,95;127,50;0,50"/><polyline label="x" points="0,0;5,5"/>'
            '<box label="rock" xtl="0" ytl="0" xbr="20" ybr="20"/></image></annotations>')
    (tmp_path / "v.xml").write_text(cvat)
    out = m.with_name("v.yaml")
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(tmp_path / "v.xml"),
                 "--out", str(out), "--box-size", "12"]) == 0
    assert len(load_manifest(out).frame("images__b").anchors) == 5


def test_colour_masks_through_a_table(tmp_path: Path):
    rng = np.random.default_rng(0)
    write_png(tmp_path / "img" / "a.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:, : W // 2] = (0, 200, 0)
    rgb[:, W // 2:] = (128, 128, 128)
    write_png(tmp_path / "masks" / "a.png", rgb)
    (tmp_path / "t.csv").write_text("id,name,r,g,b\n1,road,128,128,128\n4,grass,0,200,0\n")
    assert main(["import", "folder", "--root", str(tmp_path / "img"), "--masks", str(tmp_path / "masks"),
                 "--colors", str(tmp_path / "t.csv"), "--out", str(tmp_path / "o" / "m.yaml")]) == 0
    m = load_manifest(tmp_path / "o" / "m.yaml")
    ids = m.load_mask(m.frames[0])
    assert ids[0, 0] == 4 and ids[0, -1] == 1 and [c.name for c in m.classes] == ["road", "grass"]
    rgb[0, 0] = (1, 2, 3)
    write_png(tmp_path / "masks" / "a.png", rgb)
    from offroadlib.data.adapters.folder import import_folder

    with pytest.raises(OffroadError, match=r"a\.png.*\[1, 2, 3\] \(1 px\)"):
        import_folder(tmp_path / "img", tmp_path / "o2" / "m.yaml", masks=tmp_path / "masks", colors=tmp_path / "t.csv")
    assert not (tmp_path / "o2" / "m.yaml").exists()
