"""LabelMe import: round trip of a hand-made file, and one clear error per malformed input."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
from offroadlib.data.records import Calibration, Frame


def tiny_manifest(tmp: Path) -> Path:
    """Two 64x48 frames, images img/a.png and img/b.png."""
    rng = np.random.default_rng(0)
    for n in ("a", "b"):
        write_png(tmp / "img" / f"{n}.png", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    m = Manifest(dataset="t", calibration=Calibration(image_size=(64, 48)),
                 frames=[Frame(id=f"f{n}", image=f"img/{n}.png") for n in ("a", "b")])
    return save_manifest(m, tmp / "m.yaml")


def _lm(path: Path, image: str, shapes: list, w: int = 64, h: int = 48) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"version": "5.4.1", "imagePath": image, "imageWidth": w, "imageHeight": h,
                                "imageData": None, "shapes": shapes}))
    return path


def _rect(label, p0, p1):
    return {"label": label, "points": [p0, p1], "shape_type": "rectangle", "flags": {}}


def test_round_trip_folder_of_files(tmp_path: Path, capsys):
    m = tiny_manifest(tmp_path)
    _lm(tmp_path / "lm" / "a.json", "../img/a.png", [_rect("road", [40, 30], [10, 10]), _rect("grass", [0, 0], [16, 16]),
                                                     _rect("road", [30, 20], [62, 46]),
                                                     {"label": "bush", "points": [[63, 1]], "shape_type": "point"}])
    _lm(tmp_path / "lm" / "b.json", "b.png", [_rect("tree", [1, 2], [11, 22]), _rect("grass", [20, 20], [40, 48.3])])
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "labelme", "--manifest", str(m), "--input", str(tmp_path / "lm"),
                 "--out", str(out), "--box-size", "8"]) == 0
    assert "6 boxes imported" in capsys.readouterr().out
    m2 = load_manifest(out)
    fa, fb = m2.frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[10, 10, 30, 20], [0, 0, 16, 16], [30, 20, 32, 26], [56, 0, 8, 8]])
    names = json.loads(out.with_name("m2.anchor_labels.json").read_text())
    assert names == {"fa": ["bush", "grass", "road"], "fb": ["grass", "tree"]}
    assert fa.anchor_labels().tolist() == [2, 1, 2, 0]
    assert fb.anchor_labels().tolist() == [1, 0]
    np.testing.assert_allclose(fb.anchor_boxes()[1], [20, 20, 20, 28])  # 0.3 px overhang clipped


@pytest.mark.parametrize("content, field, message", [
    ("{not json", None, "malformed JSON"),
    (json.dumps({"shapes": []}), "imagePath", "missing or empty 'imagePath'"),
    (json.dumps({"imagePath": "a.png", "shapes": [{"label": "x", "points": [[1, 2]], "shape_type": "polygon"}]}),
     "points", "a polygon needs at least 3 points"),
    (json.dumps({"imagePath": "a.png", "shapes": [{"label": "x", "points": [[1, "q"], [3, 4]], "shape_type": "rectangle"}]}),
     "points", "list of [x, y] numbers"),
    (json.dumps({"imagePath": "a.png", "shapes": [{"label": "", "points": [[1, 2], [3, 4]], "shape_type": "rectangle"}]}),
     "label", "missing or empty 'label'"),
    (json.dumps({"imagePath": "a.png", "shapes": [_rect("x", [70, 40], [90, 47])]}), "--input", "no boxes inside the image"),
    (json.dumps({"imagePath": "zz.png", "shapes": [_rect("x", [1, 1], [5, 5])]}), "imagePath", "'zz.png' is not a frame"),
    (json.dumps({"imagePath": "a.png", "imageWidth": 640, "imageHeight": 480, "shapes": [_rect("x", [1, 1], [5, 5])]}),
     "width/height", "640x480"),
])
def test_malformed_inputs_one_error_each_and_no_output(tmp_path: Path, capsys, content, field, message):
    m = tiny_manifest(tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "labelme", "--manifest", str(m), "--input", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.json" in err and message in err, err
    if field:
        assert f"field '{field}'" in err, err
    assert not out.exists() and not out.with_name("m2.anchor_labels.json").exists()


def test_output_must_stay_in_the_manifest_folder(tmp_path: Path):
    m = tiny_manifest(tmp_path)
    f = _lm(tmp_path / "a.json", "a.png", [_rect("x", [1, 1], [5, 5])])
    from offroadlib.data.adapters._anchors import attach_anchors
    from offroadlib.data.adapters.labelme import read_labelme

    with pytest.raises(OffroadError, match="must lie in the manifest's folder"):
        attach_anchors(load_manifest(m), read_labelme(f), tmp_path / "sub" / "m2.yaml")
