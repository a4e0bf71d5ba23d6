"""Label Studio JSON import: each result type in percent of the image, against the same shapes in pixels; the
annotator's first annotation only; one error per malformed input, nothing written."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.cli import main
from offroadlib.data.adapters.labelstudio import read_labelstudio
from offroadlib.data.manifest import load_manifest

from test_import_labelme import tiny_manifest

W, H = 64, 48


def _res(kind: str, label: str, **value) -> dict:
    return {"type": kind, "from_name": "label", "to_name": "image", "original_width": W, "original_height": H,
            "image_rotation": 0, "value": {**value, kind: [label]}}


def _task(image: str, results: list, **extra) -> dict:
    return {"id": 1, "data": {"image": image}, "annotations": [{"id": 1, "result": results, "was_cancelled": False}],
            **extra}


def test_each_result_type_lands_in_pixels(tmp_path: Path, capsys):
    m = tiny_manifest(tmp_path)
    pct = lambda x, y: [100 * x / W, 100 * y / H]  # noqa: E731
    tasks = [
        _task("/data/upload/3/1a2b3c4d-a.png", [
            _res("rectanglelabels", "gravel", x=100 * 2 / W, y=100 * 4 / H, width=100 * 20 / W, height=100 * 10 / H,
                 rotation=0),
            _res("keypointlabels", "bush", x=100 * 40 / W, y=100 * 30 / H, width=0.5),
            _res("brushlabels", "mud", format="rle", rle=[1, 2, 3])],
              predictions=[{"result": [_res("rectanglelabels", "model", x=0, y=0, width=50, height=50)]}]),
        {"id": 2, "data": {"image": "/data/local-files/?d=drive%2Fimg%2Fb.png"}, "annotations": [
            {"result": [_res("rectanglelabels", "cancelled", x=0, y=0, width=10, height=10)], "was_cancelled": True},
            {"result": [_res("polygonlabels", "road", points=[pct(0, 47), pct(63, 47), pct(63, 24), pct(0, 24)]),
                        _res("ellipselabels", "rock", x=100 * 32 / W, y=100 * 10 / H, radiusX=100 * 20 / W,
                             radiusY=100 * 8 / H, rotation=0)]}]}]
    f = tmp_path / "export.json"
    f.write_text(json.dumps(tasks))
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "labelstudio", "--manifest", str(m), "--input", str(f), "--out", str(out),
                 "--box-size", "8", "--per-polygon", "3"]) == 0
    printed = capsys.readouterr().out
    assert "1 shape(s) skipped" in printed and "brushlabels" in printed, printed
    fa, fb = load_manifest(out).frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[2, 4, 20, 10], [36, 26, 8, 8]], atol=1e-9)
    labels = json.loads((tmp_path / "m2.anchor_labels.json").read_text())
    assert labels == {"fa": ["bush", "gravel"], "fb": ["road", "rock"]}  # no 'model', no 'cancelled'
    boxes, lab = fb.anchor_boxes(), fb.anchor_labels()
    assert len(boxes) == 6
    yy, xx = np.mgrid[0:H, 0:W]
    ellipse = ((xx - 32) / 20.0) ** 2 + ((yy - 10) / 8.0) ** 2 <= 1
    for (x, y, w, h), k in zip(boxes.astype(int), lab):
        if labels["fb"][k] == "rock":
            assert ellipse[y:y + h, x:x + w].mean() >= 0.9
        else:
            assert y >= 24 - 1 and y + h <= 48


def test_rotated_rectangle_is_the_region_its_corners_enclose(tmp_path: Path):
    """Label Studio rotates a rectangle about its top-left corner: at 90 degrees a 20 x 10 box at (30, 5)
    covers x in [20, 30], y in [5, 25]."""
    box = _res("rectanglelabels", "x", x=100 * 30 / W, y=100 * 5 / H, width=100 * 20 / W, height=100 * 10 / H,
               rotation=90)
    (tmp_path / "r.json").write_text(json.dumps([_task("a.png", [box])]))
    r = read_labelstudio(tmp_path / "r.json")[0]
    assert r.kind == "polygon"
    np.testing.assert_allclose(r.box, (20, 5, 10, 20), atol=1e-9)


@pytest.mark.parametrize("content, field, message", [
    ({"tasks": []}, None, "a list of tasks"),
    ([{"image": "a.png", "grass": []}], None, "JSON-MIN"),
    ([{"data": {}, "annotations": []}], "data.image", "needs 'data.image'"),
    ([_task("a.png", [{"type": "rectanglelabels", "value": {"x": 1, "y": 1, "width": 1, "height": 1,
                                                            "rectanglelabels": ["g"]}}])],
     "original_width", "original_width"),
    ([_task("a.png", [_res("rectanglelabels", "g", x="q", y=1, width=1, height=1)])], "value.x", "needs a number 'x'"),
    ([_task("a.png", [{**_res("polygonlabels", "g", points=[[1, 1], [2, 2]])}])], "value.points", ">= 3"),
    ([_task("a.png", [{**_res("rectanglelabels", "g", x=1, y=1, width=1, height=1), "value": {"x": 1, "y": 1,
                                                                                           "width": 1, "height": 1}}])],
     "value.rectanglelabels", "non-empty 'rectanglelabels'"),
    ([_task("zz.png", [_res("rectanglelabels", "g", x=1, y=1, width=10, height=10)])], "data.image", "'zz.png' is not"),
    ([{**_task("a.png", [_res("rectanglelabels", "g", x=1, y=1, width=10, height=10)]),
       "annotations": [{"result": [{**_res("rectanglelabels", "g", x=1, y=1, width=10, height=10),
                                    "original_width": 640, "original_height": 480}]}]}], "width/height", "640x480"),
])
def test_malformed_exports_one_error_and_no_output(tmp_path: Path, capsys, content, field, message):
    m = tiny_manifest(tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(content))
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "labelstudio", "--manifest", str(m), "--input", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.json" in err and message in err, err
    if field:
        assert f"field '{field}'" in err, err
    assert not out.exists()
