"""COCO import: round trip of a hand-made file, and one clear error per malformed input."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.cli import main
from offroadlib.data.manifest import load_manifest

from test_import_labelme import tiny_manifest

DOC = {
    "info": {"description": "hand-made"},
    "images": [{"id": 10, "file_name": "a.png", "width": 64, "height": 48},
               {"id": 11, "file_name": "subdir/b.png", "width": 64, "height": 48}],
    "categories": [{"id": 1, "name": "dirt"}, {"id": 2, "name": "tree"}, {"id": 3, "name": "water"}],
    "annotations": [
        {"id": 1, "image_id": 10, "category_id": 2, "bbox": [0, 0, 10, 12], "area": 120, "iscrowd": 0},
        {"id": 2, "image_id": 10, "category_id": 1, "bbox": [20.5, 30, 16, 18]},
        {"id": 3, "image_id": 11, "category_id": 3, "bbox": [1, 1, 5, 5]},
        {"id": 4, "image_id": 10, "category_id": 2, "bbox": [40, 4, 24, 24]},
    ],
}


def test_round_trip(tmp_path: Path):
    m = tiny_manifest(tmp_path)
    f = tmp_path / "coco.json"
    f.write_text(json.dumps(DOC))
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "coco", "--manifest", str(m), "--input", str(f), "--out", str(out)]) == 0
    m2 = load_manifest(out)
    fa, fb = m2.frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[0, 0, 10, 12], [20.5, 30, 16, 18], [40, 4, 24, 24]])
    assert fa.anchor_labels().tolist() == [1, 0, 1]  # sorted names: dirt 0, tree 1
    assert fb.anchor_labels().tolist() == [0] and fb.anchor_boxes().tolist() == [[1, 1, 5, 5]]
    assert json.loads((tmp_path / "m2.anchor_labels.json").read_text()) == {"fa": ["dirt", "tree"], "fb": ["water"]}


def _mut(fn):
    d = copy.deepcopy(DOC)
    fn(d)
    return json.dumps(d)


@pytest.mark.parametrize("content, record, field, message", [
    ('{"images": [', None, None, "malformed JSON"),
    (_mut(lambda d: d.pop("annotations")), None, "annotations", "must be a list"),
    (_mut(lambda d: d["annotations"][1].update(image_id=99)), "annotations[1] (id 2)", "image_id", "99 is not in 'images'"),
    (_mut(lambda d: d["annotations"][0].update(category_id=9)), "annotations[0] (id 1)", "category_id", "not in 'categories'"),
    (_mut(lambda d: d["annotations"][2].update(bbox=[1, 2, 3])), "annotations[2] (id 3)", "bbox", "4 numbers"),
    (_mut(lambda d: d["annotations"][3].update(bbox=[5, 4, -2, 24])), "annotations[3] (id 4)", "bbox", "positive size"),
    (_mut(lambda d: d["images"][1].update(file_name="nope.png")), "annotations[2] (id 3)", "file_name", "'nope.png' is not a frame"),
    (_mut(lambda d: d["images"].append({"id": 10, "file_name": "c.png"})), "images[2]", "id", "duplicate image id"),
])
def test_malformed_inputs_one_error_each_and_no_output(tmp_path: Path, capsys, content, record, field, message):
    m = tiny_manifest(tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "coco", "--manifest", str(m), "--input", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.json" in err and message in err, err
    if record:
        assert record in err, err
    if field:
        assert f"field '{field}'" in err, err
    assert not out.exists()


def test_label_studio_upload_prefix_is_dropped(tmp_path: Path):
    """Label Studio renames an uploaded 'a.png' to '1a2b3c4d-a.png' and its COCO export names that file: it
    matches frame a; a name that matches nothing, prefix dropped or not, is still one error."""
    from offroadlib.data.adapters._anchors import import_records
    from offroadlib.data.adapters.coco import read_coco
    from offroadlib.errors import OffroadError
    from offroadlib.data.manifest import load_manifest

    from test_import_labelme import tiny_manifest

    m = tiny_manifest(tmp_path)
    coco = {"images": [{"id": 1, "file_name": "images/1a2b3c4d-a.png", "width": 64, "height": 48}],
            "categories": [{"id": 1, "name": "dirt"}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [1, 2, 30, 20]}]}
    p = tmp_path / "ls.json"
    p.write_text(json.dumps(coco))
    new, _ = import_records(load_manifest(m), read_coco(p), tmp_path / "m2.yaml")
    assert new.frame("fa").anchor_boxes().tolist() == [[1, 2, 30, 20]]
    coco["images"][0]["file_name"] = "images/1a2b3c4d-zz.png"
    p.write_text(json.dumps(coco))
    with pytest.raises(OffroadError, match="'images/1a2b3c4d-zz.png' is not a frame"):
        import_records(load_manifest(m), read_coco(p), tmp_path / "m3.yaml")
