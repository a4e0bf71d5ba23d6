"""CVAT-for-images import: round trip, malformed XML, entity expansion refused, no output on error."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.cvat import read_cvat
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.data.manifest import load_manifest

from test_import_labelme import tiny_manifest

XML = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><name>t</name></task></meta>
  <image id="0" name="a.png" width="64" height="48">
    <box label="gravel" source="manual" occluded="0" xtl="1.00" ytl="2.00" xbr="21.00" ybr="12.00" z_order="0"/>
    <box label="bush" occluded="0" xtl="30" ytl="30" xbr="64.2" ybr="48"><attribute name="a">x</attribute></box>
    <tag label="sunny"/>
    <points label="bush" points="10,40;62,2"/>
  </image>
  <image id="1" name="frames/b.png" width="64" height="48">
    <box label="gravel" xtl="5" ytl="5" xbr="15" ybr="15"/>
  </image>
</annotations>
"""


def test_round_trip(tmp_path: Path):
    m = tiny_manifest(tmp_path)
    f = tmp_path / "ann.xml"
    f.write_text(XML)
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(f), "--out", str(out),
                 "--box-size", "8"]) == 0
    fa, fb = load_manifest(out).frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[1, 2, 20, 10], [30, 30, 34, 18], [6, 36, 8, 8], [56, 0, 8, 8]])
    assert fa.anchor_labels().tolist() == [1, 0, 0, 0]  # bush 0, gravel 1
    assert fb.anchor_labels().tolist() == [0]
    assert json.loads((tmp_path / "m2.anchor_labels.json").read_text()) == {"fa": ["bush", "gravel"], "fb": ["gravel"]}


LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>
<annotations><image id="0" name="a.png"><box label="&lol2;" xtl="1" ytl="1" xbr="5" ybr="5"/></image></annotations>
"""


@pytest.mark.parametrize("content, field, message", [
    ("<annotations><image name='a.png'>", None, "malformed XML"),
    (LAUGHS, None, "entity"),
    ("<root/>", None, "expected <annotations>"),
    ("<annotations><image name='a.png'><box label='x' xtl='1' ytl='1' xbr='5'/></image></annotations>", "ybr", "missing attribute 'ybr'"),
    ("<annotations><image name='a.png'><box label='x' xtl='1' ytl='q' xbr='5' ybr='5'/></image></annotations>", "ytl", "not a number"),
    ("<annotations><image name='a.png'><box label='x' xtl='70' ytl='1' xbr='90' ybr='5'/></image></annotations>",
     "--input", "no boxes inside the image"),
    ("<annotations><image name='a.png'><polygon label='x' points='1,1;2,2'/></image></annotations>", "points", ">= 3 points"),
    ("<annotations><image name='zz.png'><box label='x' xtl='1' ytl='1' xbr='5' ybr='5'/></image></annotations>",
     "name", "'zz.png' is not a frame"),
    ("<annotations><image name='a.png' width='640' height='480'><box label='x' xtl='1' ytl='1' xbr='5' ybr='5'/>"
     "</image></annotations>", "width/height", "640x480"),
])
def test_malformed_inputs_one_error_each_and_no_output(tmp_path: Path, capsys, content, field, message):
    m = tiny_manifest(tmp_path)
    bad = tmp_path / "bad.xml"
    bad.write_text(content)
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.xml" in err and message in err, err
    if field:
        assert f"field '{field}'" in err, err
    assert not out.exists()


def test_doctype_refused_without_defusedxml(tmp_path: Path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_defused(name, *a, **k):
        if name.startswith("defusedxml"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_defused)
    f = tmp_path / "x.xml"
    f.write_text(LAUGHS)
    with pytest.raises(OffroadError, match=r"x.xml: DOCTYPE/ENTITY declarations are refused"):
        read_cvat(f)
    f.write_text(XML)
    assert len(read_cvat(f)) == 5
