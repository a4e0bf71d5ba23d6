"""Annotation imports (``anchors import labelme|coco|cvat``) and ``anchors simulate`` on bad input:
malformed JSON/XML, wrong types, missing fields, boxes off the image or of zero size, unknown images,
XML entity attacks, output paths that leave the manifest's folder."""
from __future__ import annotations

import copy
import json
import os
from pathlib import Path

import pytest

LABELME = {"imagePath": "000000.png", "imageWidth": 16, "imageHeight": 12, "shapes": [
    {"label": "road", "shape_type": "rectangle", "points": [[0, 0], [4, 4]]},
    {"label": "grass", "shape_type": "rectangle", "points": [[10, 6], [14, 10]]}]}
COCO = {"images": [{"id": 1, "file_name": "000000.png", "width": 16, "height": 12}],
        "categories": [{"id": 1, "name": "road"}, {"id": 2, "name": "grass"}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 4, 4]},
                        {"id": 2, "image_id": 1, "category_id": 2, "bbox": [10, 6, 4, 4]}]}
CVAT = ('<annotations><image id="0" name="000000.png" width="16" height="12">'
        '<box label="road" xtl="0" ytl="0" xbr="4" ybr="4"/><box label="grass" xtl="10" ytl="6" xbr="14" ybr="10"/>'
        '</image></annotations>')


def _run_import(fault, dataset, fmt, payload, names, case, out="anchors.yaml", raw=False):
    ds = dataset.parent
    ann = ds.parent / f"ann.{'xml' if fmt == 'cvat' else 'json'}"
    ann.write_text(payload if raw or fmt == "cvat" else json.dumps(payload))
    out_path = out if os.path.isabs(out) else str(ds / out)
    fault.cli_refuses(["anchors", "import", fmt, "--manifest", dataset, "--input", ann, "--out", out_path],
                      names, watch=[ds.parent], name=f"anchors import {fmt}: {case}")


@pytest.mark.parametrize("fmt,payload", [("labelme", LABELME), ("coco", COCO), ("cvat", CVAT)])
def test_valid_imports_pass(dataset, fmt, payload):
    """The control: each valid file imports (2 anchors, 2 labels on frame 000000)."""
    from offroadlib.cli import main
    from offroadlib.data.manifest import load_manifest

    ann = dataset.parent.parent / f"ann.{'xml' if fmt == 'cvat' else 'json'}"
    ann.write_text(payload if fmt == "cvat" else json.dumps(payload))
    out = dataset.parent / "anchors.yaml"
    assert main(["anchors", "import", fmt, "--manifest", str(dataset), "--input", str(ann), "--out", str(out)]) == 0
    f = load_manifest(out).frame("000000")
    assert f.anchor_boxes().tolist() == [[0, 0, 4, 4], [10, 6, 4, 4]] and sorted(f.anchor_labels().tolist()) == [0, 1]


def _lm(fn):
    d = copy.deepcopy(LABELME)
    fn(d)
    return d


def _coco(fn):
    d = copy.deepcopy(COCO)
    fn(d)
    return d


LABELME_CASES = [
    ("malformed JSON", '{"imagePath": "000000.png", "shapes": [', ["ann.json", "malformed JSON"]),
    ("a list", [1, 2], ["ann.json", "object"]),
    ("missing imagePath", _lm(lambda d: d.pop("imagePath")), ["ann.json", "imagePath"]),
    ("imagePath a number", _lm(lambda d: d.__setitem__("imagePath", 3)), ["ann.json", "imagePath"]),
    ("shapes a dict", _lm(lambda d: d.__setitem__("shapes", {})), ["ann.json", "shapes"]),
    ("width a word", _lm(lambda d: d.__setitem__("imageWidth", "wide")), ["ann.json", "imageWidth"]),
    ("missing label", _lm(lambda d: d["shapes"][0].pop("label")), ["ann.json", "label"]),
    ("points words", _lm(lambda d: d["shapes"][0].__setitem__("points", [["a", "b"], [1, 2]])), ["ann.json", "points"]),
    ("rectangle of 3 points", _lm(lambda d: d["shapes"][0].__setitem__("points", [[0, 0], [1, 1], [2, 2]])), ["ann.json", "points"]),
    ("polygon of 2 points", _lm(lambda d: d["shapes"][0].__setitem__("shape_type", "polygon")), ["ann.json", "shapes[0]", "points", "3 points"]),
    ("circle of 3 points", _lm(lambda d: d["shapes"][0].update(shape_type="circle", points=[[1, 1], [2, 2], [3, 3]])),
     ["ann.json", "shapes[0]", "points", "circle"]),
    ("shape_type a number", _lm(lambda d: d["shapes"][0].__setitem__("shape_type", 7)), ["ann.json", "shape_type"]),
    ("polygon with NaN", '{"imagePath": "000000.png", "shapes": [{"label": "a", "shape_type": "polygon", '
                         '"points": [[NaN, 0], [4, 4], [0, 4]]}]}', ["ann.json", "shapes[0]", "points"]),
    ("unknown image", _lm(lambda d: d.__setitem__("imagePath", "zzz.png")), ["ann.json", "imagePath", "zzz.png"]),
    ("size mismatch", _lm(lambda d: d.__setitem__("imageWidth", 32)), ["ann.json", "32x12"]),
    ("every box off the image", _lm(lambda d: [sh.__setitem__("points", [[20, 20], [30, 30]]) for sh in d["shapes"]]),
     ["ann.json", "no boxes inside", "points"]),
    ("zero-size box", _lm(lambda d: d["shapes"][0].__setitem__("points", [[3, 3], [3, 3]])), ["ann.json", "points"]),
    ("NaN corner", '{"imagePath": "000000.png", "shapes": [{"label": "a", "shape_type": "rectangle", '
                   '"points": [[NaN, 0], [4, 4]]}]}', ["ann.json", "points"]),
    ("no shapes", _lm(lambda d: d.__setitem__("shapes", [])), ["--input", "no boxes"]),
]


@pytest.mark.parametrize("case,payload,names", LABELME_CASES, ids=[c[0] for c in LABELME_CASES])
def test_labelme_refused(dataset, fault, case, payload, names):
    _run_import(fault, dataset, "labelme", payload, names, case, raw=isinstance(payload, str))


COCO_CASES = [
    ("malformed JSON", '{"images": [}', ["ann.json", "malformed JSON"]),
    ("images not a list", _coco(lambda d: d.__setitem__("images", {})), ["ann.json", "images"]),
    ("image without file_name", _coco(lambda d: d["images"][0].pop("file_name")), ["ann.json", "images[0]", "file_name"]),
    ("duplicate image id", _coco(lambda d: d["images"].append(dict(d["images"][0]))), ["ann.json", "images[1]", "id"]),
    ("width a word", _coco(lambda d: d["images"][0].__setitem__("width", "w")), ["ann.json", "width"]),
    ("category without name", _coco(lambda d: d["categories"][0].pop("name")), ["ann.json", "categories[0]", "name"]),
    ("unknown image_id", _coco(lambda d: d["annotations"][0].__setitem__("image_id", 9)), ["ann.json", "image_id"]),
    ("unknown category_id", _coco(lambda d: d["annotations"][0].__setitem__("category_id", 9)), ["ann.json", "category_id"]),
    ("bbox of 3", _coco(lambda d: d["annotations"][0].__setitem__("bbox", [0, 0, 4])), ["ann.json", "bbox"]),
    ("bbox words", _coco(lambda d: d["annotations"][0].__setitem__("bbox", ["a", 0, 4, 4])), ["ann.json", "bbox"]),
    ("bbox zero width", _coco(lambda d: d["annotations"][0].__setitem__("bbox", [0, 0, 0, 4])), ["ann.json", "bbox", "positive"]),
    ("bbox negative height", _coco(lambda d: d["annotations"][0].__setitem__("bbox", [0, 4, 4, -4])), ["ann.json", "bbox"]),
    ("every bbox off the image", _coco(lambda d: [a.__setitem__("bbox", [20, 20, 8, 8]) for a in d["annotations"]]),
     ["ann.json", "no boxes inside", "bbox"]),
    ("segmentation ring odd", _coco(lambda d: d["annotations"][0].__setitem__("segmentation", [[0, 0, 4, 4, 0]])),
     ["ann.json", "annotations[0]", "segmentation[0]"]),
    ("segmentation of words", _coco(lambda d: d["annotations"][0].__setitem__("segmentation", [["a", "b", "c", "d", "e", "f"]])),
     ["ann.json", "annotations[0]", "segmentation[0]"]),
    ("bbox inf", '{"images": [{"id": 1, "file_name": "000000.png"}], "categories": [{"id": 1, "name": "a"}], '
                 '"annotations": [{"image_id": 1, "category_id": 1, "bbox": [0, 0, Infinity, 4]}]}', ["ann.json", "bbox"]),
    ("annotation a number", _coco(lambda d: d["annotations"].__setitem__(0, 5)), ["ann.json", "annotations[0]"]),
    ("unknown file", _coco(lambda d: d["images"][0].__setitem__("file_name", "x/zzz.png")), ["ann.json", "zzz.png"]),
]


@pytest.mark.parametrize("case,payload,names", COCO_CASES, ids=[c[0] for c in COCO_CASES])
def test_coco_refused(dataset, fault, case, payload, names):
    _run_import(fault, dataset, "coco", payload, names, case, raw=isinstance(payload, str))


BOMB = ('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;">'
        '<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]><annotations><image name="&lol3;"/></annotations>')
XXE = ('<?xml version="1.0"?><!DOCTYPE a [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>'
       '<annotations><image id="0" name="&xxe;" width="16" height="12"/></annotations>')
CVAT_CASES = [
    ("malformed XML", "<annotations><image></annotations>", ["ann.xml", "malformed XML"]),
    ("not XML", "hello", ["ann.xml", "malformed XML"]),
    ("wrong root", "<tasks/>", ["ann.xml", "annotations"]),
    ("entity bomb", BOMB, ["ann.xml", "refused"]),
    ("external entity", XXE, ["ann.xml", "refused"]),
    ("image without name", CVAT.replace(' name="000000.png"', ""), ["ann.xml", "image[0]", "name"]),
    ("box without xtl", CVAT.replace(' xtl="0"', ""), ["ann.xml", "xtl"]),
    ("xtl a word", CVAT.replace('xtl="0"', 'xtl="left"'), ["ann.xml", "xtl"]),
    ("box label empty", CVAT.replace('label="road"', 'label=""'), ["ann.xml", "label"]),
    ("polygon of 2 points", CVAT.replace("</image>", '<polygon label="a" points="0,0;1,1"/></image>'), ["ann.xml", "polygon", "points"]),
    ("polygon of words", CVAT.replace("</image>", '<polygon label="a" points="a,b;c,d;e,f"/></image>'), ["ann.xml", "polygon", "points"]),
    ("every box off the image", CVAT.replace('xtl="0" ytl="0" xbr="4" ybr="4"', 'xtl="20" ytl="20" xbr="24" ybr="24"')
     .replace('xtl="10" ytl="6" xbr="14" ybr="10"', 'xtl="30" ytl="20" xbr="34" ybr="24"'), ["ann.xml", "no boxes inside"]),
    ("zero-size box", CVAT.replace('xbr="4"', 'xbr="0"'), ["ann.xml", "positive"]),
    ("inverted box", CVAT.replace('xtl="0" ytl="0" xbr="4"', 'xtl="4" ytl="0" xbr="0"'), ["ann.xml", "positive"]),
    ("NaN corner", CVAT.replace('ytl="0"', 'ytl="nan"'), ["ann.xml"]),
    ("points malformed", CVAT.replace("</image>", '<points label="a" points="1;2"/></image>'), ["ann.xml", "points"]),
    ("unknown image", CVAT.replace("000000.png", "zzz.png"), ["ann.xml", "zzz.png"]),
    ("size mismatch", CVAT.replace('height="12"', 'height="99"'), ["ann.xml", "16x99"]),
]


@pytest.mark.parametrize("case,payload,names", CVAT_CASES,
                         ids=[c.values[0] if hasattr(c, "marks") else c[0] for c in CVAT_CASES])
def test_cvat_refused(dataset, fault, case, payload, names):
    _run_import(fault, dataset, "cvat", payload, names, case)


def test_missing_inputs_refused(dataset, fault, tmp_path):
    for fmt in ("labelme", "coco", "cvat"):
        fault.cli_refuses(["anchors", "import", fmt, "--manifest", dataset, "--input", tmp_path / "none.json",
                           "--out", dataset.parent / "a.yaml"], ["none.json"], watch=[tmp_path], name=f"{fmt}: input missing")
    (tmp_path / "lm").mkdir()
    fault.cli_refuses(["anchors", "import", "labelme", "--manifest", dataset, "--input", tmp_path / "lm",
                       "--out", dataset.parent / "a.yaml"], ["lm", "no LabelMe"], watch=[tmp_path], name="labelme: empty folder")
    fault.cli_refuses(["anchors", "import", "coco", "--manifest", tmp_path / "nope.yaml", "--input", tmp_path / "x.json",
                       "--out", tmp_path / "a.yaml"], ["nope.yaml", "not found"], watch=[tmp_path], name="import: manifest missing")


OUT_CASES = [
    ("out escapes with ..", "../anchors.yaml", ["anchors.yaml", "--out", "manifest's folder"]),
    ("out absolute elsewhere", "ABS", ["anchors.yaml", "--out", "manifest's folder"]),
    ("out not yaml", "anchors.txt", ["anchors.txt", "--out", ".yaml"]),
    ("out in a subfolder", "sub/anchors.yaml", ["anchors.yaml", "--out", "manifest's folder"]),
    ("out through a symlinked folder", "link/anchors.yaml", ["anchors.yaml", "--out", "manifest's folder"]),
]


@pytest.mark.parametrize("case,out,names", OUT_CASES, ids=[c[0] for c in OUT_CASES])
def test_output_outside_the_manifest_folder_refused(dataset, fault, tmp_path, case, out, names):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    os.symlink(elsewhere, dataset.parent / "link")
    if out == "ABS":
        out = str(elsewhere / "anchors.yaml")
    _run_import(fault, dataset, "coco", COCO, names, case, out=out)
    argv = ["anchors", "simulate", "--manifest", dataset, "--out", out if os.path.isabs(out) else dataset.parent / out]
    fault.cli_refuses(argv, names, watch=[tmp_path], name=f"anchors simulate: {case}")


SIM_CASES = [
    ("zero per frame", ["--per-frame", "0"], ["--per-frame"]),
    ("split without masks", ["--frames", "test"], ["--frames"]),
    ("box size 0", ["--box-size", "0"], ["--box-size"]),
    ("purity 0", ["--purity", "0"], ["purity"]),
    ("purity 2", ["--purity", "2"], ["purity"]),
    ("groups table missing", ["--groups", "NOPE"], ["nope_groups.yaml"]),
    ("groups table malformed", ["--groups", "BAD"], ["bad_groups.yaml", "malformed YAML"]),
]


@pytest.mark.parametrize("case,extra,names", SIM_CASES,
                         ids=[c.values[0] if hasattr(c, "marks") else c[0] for c in SIM_CASES])
def test_simulate_refused(dataset, fault, tmp_path, case, extra, names):
    from .faultkit import read_doc, write_doc

    if case == "split without masks":
        doc = read_doc(dataset)
        doc["frames"][1].pop("mask")
        write_doc(dataset, doc)
    extra = [str(tmp_path / "nope_groups.yaml") if e == "NOPE" else e for e in extra]
    if "BAD" in extra:
        (tmp_path / "bad_groups.yaml").write_text("groups: [\n")
        extra = [str(tmp_path / "bad_groups.yaml") if e == "BAD" else e for e in extra]
    fault.cli_refuses(["anchors", "simulate", "--manifest", dataset, "--out", dataset.parent / "sim.yaml", *extra],
                      names, watch=[tmp_path], name=f"anchors simulate: {case}")
