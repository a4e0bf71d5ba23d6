"""Annotation files as people make them: polygons and drawn masks -> boxes inside, clipping reported,
original file names matched after ``import folder``, colour masks through a table."""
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
                            {"id": 2, "image_id": 1, "category_id": 2, "bbox": [0, 0, 40, 40]}]}
    (tmp_path / "c.json").write_text(json.dumps(coco))
    out = m.with_name("c.yaml")
    assert main(["anchors", "import", "coco", "--manifest", str(m), "--input", str(tmp_path / "c.json"),
                 "--out", str(out), "--box-size", "12"]) == 0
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


def _region_mask() -> np.ndarray:
    """An L-shaped terrain region in the lower left of the W x H image, and a notch cut out of it."""
    m = np.zeros((H, W), bool)
    m[50:96, 0:70] = True
    m[50:70, 40:70] = False
    m[80:90, 10:20] = False
    return m


def _runs(bits: np.ndarray) -> list[int]:
    """Run lengths of a flat bool array, unset first (a reference written out slowly, for the test)."""
    out, cur, n = [], False, 0
    for b in bits.tolist():
        if b == cur:
            n += 1
        else:
            out.append(n)
            cur, n = b, 1
    return out + [n]


def _mask_inputs(tmp: Path, mask: np.ndarray) -> dict[str, tuple[str, Path]]:
    """The same mask on frame a as each tool exports it: {tool: (format, file)}."""
    import base64
    import io

    from PIL import Image
    from pycocotools import mask as cmask

    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    crop = mask[y0:y1, x0:x1]
    files = {}
    img = {"id": 1, "file_name": "a.png", "width": W, "height": H}
    for name, counts in (("coco_list", _runs(mask.flatten(order="F"))),
                         ("coco_string", cmask.encode(np.asfortranarray(mask.astype(np.uint8)))["counts"].decode())):
        p = tmp / f"{name}.json"
        p.write_text(json.dumps({"images": [img], "categories": [{"id": 3, "name": "mud"}], "annotations": [
            {"id": 1, "image_id": 1, "category_id": 3, "bbox": [0, 0, 1, 1], "iscrowd": 1,
             "segmentation": {"size": [H, W], "counts": counts}}]}))
        files[name] = ("coco", p)
    p = tmp / "cvat.xml"
    p.write_text(f'<annotations><image id="0" name="a.png" width="{W}" height="{H}"><mask label="mud" source="manual" '
                 f'rle="{", ".join(map(str, _runs(crop.flatten())))}" left="{x0}" top="{y0}" width="{x1 - x0}" '
                 f'height="{y1 - y0}" z_order="0"/></image></annotations>')
    files["cvat"] = ("cvat", p)
    buf = io.BytesIO()
    Image.fromarray(crop.astype(np.uint8) * 255).save(buf, format="PNG")
    files["labelme"] = ("labelme", _labelme(tmp / "lm" / "a.json", "a.png", [
        {"label": "mud", "shape_type": "mask", "points": [[int(x0), int(y0)], [int(x1 - 1), int(y1 - 1)]],
         "mask": base64.b64encode(buf.getvalue()).decode()}]))
    return files


def test_drawn_masks_from_labelme_coco_and_cvat_give_the_same_boxes_inside(tmp_path: Path):
    """A brush / SAM mask is a region like a polygon: the same mask, in each tool's own encoding, gives the
    same boxes, each at least 90 % inside the mask (notch included)."""
    m = _folder(tmp_path)
    mask = _region_mask()
    got = {}
    for tool, (fmt, path) in _mask_inputs(tmp_path, mask).items():
        out = m.with_name(f"{tool}.yaml")
        assert main(["anchors", "import", fmt, "--manifest", str(m), "--input", str(path), "--out", str(out),
                     "--box-size", "12", "--per-polygon", "4"]) == 0, tool
        got[tool] = load_manifest(out).frame("images__a").anchor_boxes()
    ref = got.pop("coco_list")
    assert len(ref) == 4
    for tool, boxes in got.items():
        np.testing.assert_array_equal(boxes, ref, err_msg=tool)
    for x, y, w, h in ref.astype(int):
        assert mask[y:y + h, x:x + w].mean() >= 0.9


@pytest.mark.parametrize("fmt, content, field, message", [
    ("cvat", f'<annotations><image name="a.png" width="{W}" height="{H}"><mask label="x" rle="3, 4" left="0" top="0" '
     'width="3" height="3"/></image></annotations>', "rle", "covers 7 pixels, its 3x3 box holds 9"),
    ("cvat", f'<annotations><image name="a.png" width="{W}" height="{H}"><mask label="x" rle="9" left="0" top="0" '
     'width="3" height="3"/></image></annotations>', "rle", "no pixel set"),
    ("cvat", f'<annotations><image name="a.png"><mask label="x" rle="a,b" left="0" top="0" width="3" height="3"/>'
     '</image></annotations>', "rle", "comma-separated run lengths"),
    ("labelme", json.dumps({"imagePath": "a.png", "imageWidth": W, "imageHeight": H, "shapes": [
        {"label": "x", "shape_type": "mask", "points": [[0, 0], [3, 3]], "mask": "not base64!"}]}), "mask", "base64"),
    ("coco", json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": W, "height": H}],
                         "categories": [{"id": 1, "name": "x"}], "annotations": [
        {"id": 1, "image_id": 1, "category_id": 1, "segmentation": {"size": [H, W], "counts": [1, 2]}}]}),
     "segmentation", "summing to h x w"),
    ("coco", json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": W, "height": H}],
                         "categories": [{"id": 1, "name": "x"}], "annotations": [
        {"id": 1, "image_id": 1, "category_id": 1, "segmentation": {"size": [H, W], "counts": "0"}}]}),
     "segmentation", "compressed string"),  # pycocotools would decode it, leaving the rest of the mask unset memory
    ("coco", json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": W, "height": H}],
                         "categories": [{"id": 1, "name": "x"}], "annotations": [
        {"id": 1, "image_id": 1, "category_id": 1, "segmentation": {"size": [4, 4], "counts": [3, 13]}}]}),
     "segmentation.size", "the mask is 4x4, its image 128x96"),
])
def test_malformed_masks_one_error_naming_the_field(tmp_path: Path, capsys, fmt, content, field, message):
    m = _folder(tmp_path)
    bad = tmp_path / ("bad.xml" if fmt == "cvat" else "bad.json")
    bad.write_text(content)
    out = m.with_name("x.yaml")
    assert main(["anchors", "import", fmt, "--manifest", str(m), "--input", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and bad.name in err and message in err and f"field '{field}'" in err, err
    assert not out.exists()


def test_compressed_rle_strings_decode_as_pycocotools_does():
    """COCO's compressed RLE strings, decoded here (checked, vectorised), against pycocotools' own decoder:
    random masks, masks of one or two regions, an empty and a full mask, and a 1080 x 1920 frame."""
    import warnings

    from pycocotools import mask as cmask

    from offroadlib.data.adapters.coco import _rle

    rng = np.random.default_rng(0)
    masks = [np.zeros((5, 7), np.uint8), np.ones((5, 7), np.uint8)]
    for t in range(60):
        h, w = (int(v) for v in rng.integers(1, 80, 2))
        if t % 2:
            masks.append((rng.random((h, w)) < rng.uniform(0.05, 0.95)).astype(np.uint8))
        else:
            b = np.zeros((h, w), np.uint8)
            b[rng.integers(0, h):, rng.integers(0, w):] = 1
            masks.append(b)
    big = np.zeros((1080, 1920), np.uint8)
    big[600:, :1300] = 1
    big[700:800, 200:260] = 0
    masks.append(big)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # pycocotools 2.0.11 under numpy 2
        for b in masks:
            enc = cmask.encode(np.asfortranarray(b))
            got = _rle({"size": list(b.shape), "counts": enc["counts"].decode()}, None, Path("x.json"), "r")
            np.testing.assert_array_equal(got, cmask.decode(enc).astype(bool))


def test_cvat_ellipse_is_a_region(tmp_path: Path):
    """A rotated CVAT ellipse: its boxes lie >= 90 % inside the ellipse itself, not only inside its bounding box."""
    m = _folder(tmp_path)
    cx, cy, rx, ry, rot = 64.0, 60.0, 50.0, 14.0, 30.0
    (tmp_path / "e.xml").write_text(f'<annotations><image name="a.png" width="{W}" height="{H}"><ellipse label="mud" '
                                    f'cx="{cx}" cy="{cy}" rx="{rx}" ry="{ry}" rotation="{rot}"/></image></annotations>')
    out = m.with_name("e.yaml")
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(tmp_path / "e.xml"), "--out", str(out),
                 "--box-size", "10", "--per-polygon", "4"]) == 0
    boxes = load_manifest(out).frame("images__a").anchor_boxes()
    assert len(boxes) == 4
    yy, xx = np.mgrid[0:H, 0:W]
    a = np.deg2rad(rot)
    u = (xx - cx) * np.cos(a) + (yy - cy) * np.sin(a)
    v = -(xx - cx) * np.sin(a) + (yy - cy) * np.cos(a)
    inside = (u / rx) ** 2 + (v / ry) ** 2 <= 1.0
    for x, y, w, h in boxes.astype(int):
        assert inside[y:y + h, x:x + w].mean() >= 0.9
