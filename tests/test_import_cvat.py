"""CVAT import (for images and for video): round trip, malformed XML, entity expansion refused, no output on error."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.cvat import read_cvat
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.data.adapters._anchors import import_records
from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
from offroadlib.data.records import Calibration, Frame
from offroadlib.io import write_png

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
    ("<annotations><meta><task><size>2</size></task></meta></annotations>", None, "nothing was annotated"),
    ("<annotations><meta><task><size>5</size></task></meta><track label='x'><box frame='0' keyframe='1' outside='0' "
     "xtl='1' ytl='1' xbr='5' ybr='5'/></track></annotations>", "frame", "the task: 5 frames, the manifest: 2"),
    ("<annotations><track label='x'><box frame='0' keyframe='1' outside='0' xtl='1' ytl='1' xbr='5' ybr='5'/>"
     "</track></annotations>", "frame", "no frame count"),
    ("<annotations><meta><task><size>2</size></task></meta><track label='x'><box frame='2' xtl='1' ytl='1' xbr='5' "
     "ybr='5'/></track></annotations>", "frame", "outside the task's 2 frames"),
    ("<annotations><track label='x'><box keyframe='1' xtl='1' ytl='1' xbr='5' ybr='5'/></track></annotations>",
     "frame", "missing attribute 'frame'"),
    ("<annotations><track><box frame='0' xtl='1' ytl='1' xbr='5' ybr='5'/></track></annotations>", "label",
     "missing or empty 'label'"),
    ("<annotations><meta><task><size>2</size><original_size><width>640</width><height>480</height></original_size>"
     "</task></meta><track label='x'><box frame='0' xtl='1' ytl='1' xbr='5' ybr='5'/></track></annotations>",
     "width/height", "640x480"),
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


VIDEO = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><id>1</id><size>{size}</size><mode>interpolation</mode>
    <original_size><width>64</width><height>48</height></original_size></task></meta>
  <track id="0" label="gravel" source="manual">
    <box frame="0" outside="0" occluded="0" keyframe="1" xtl="1" ytl="2" xbr="21" ybr="12" z_order="0"/>
    <box frame="1" outside="0" occluded="0" keyframe="0" xtl="3" ytl="2" xbr="23" ybr="12" z_order="0"/>
    <box frame="1" outside="1" occluded="0" keyframe="1" xtl="3" ytl="2" xbr="23" ybr="12" z_order="0"/>
  </track>
  <track id="1" label="bush" source="manual">
    <points frame="0" outside="0" occluded="0" keyframe="1" points="40,30" z_order="0"/>
  </track>
  <track id="2" label="gravel" source="manual">
    <box frame="1" outside="0" occluded="0" keyframe="1" xtl="30" ytl="30" xbr="50" ybr="40" z_order="0"/>
  </track>
  <track id="3" label="bush" source="manual">
    <polyline frame="1" outside="0" occluded="0" keyframe="1" points="1,1;5,5" z_order="0"/>
  </track>
</annotations>
"""


def test_video_task_keyframes_by_frame_number(tmp_path: Path, capsys):
    """A CVAT-for-video export on the user's own frames: shapes drawn by hand land on the n-th frame; the
    interpolated box and the shape marked outside are left out; skipped shape kinds are reported."""
    m = tiny_manifest(tmp_path)
    f = tmp_path / "video.xml"
    f.write_text(VIDEO.format(size=2))
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(f), "--out", str(out),
                 "--box-size", "8"]) == 0
    printed = capsys.readouterr().out
    assert "1 shape(s) skipped" in printed and "polyline" in printed, printed
    fa, fb = load_manifest(out).frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[1, 2, 20, 10], [36, 26, 8, 8]])
    assert json.loads((tmp_path / "m2.anchor_labels.json").read_text()) == {"fa": ["bush", "gravel"], "fb": ["gravel"]}
    assert fa.anchor_labels().tolist() == [1, 0]
    np.testing.assert_allclose(fb.anchor_boxes(), [[30, 30, 20, 10]])


def test_video_task_matches_the_exports_frame_names(tmp_path: Path):
    """Frames imported from the export's images/ folder (frame_000000.png, ...) match by name, whatever
    else the manifest holds and in whatever order."""
    rng = np.random.default_rng(1)
    names = ["frame_000001", "extra", "frame_000000"]
    for n in names:
        write_png(tmp_path / "img" / f"{n}.png", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    m = save_manifest(Manifest(dataset="t", calibration=Calibration(image_size=(64, 48)),
                               frames=[Frame(id=f"f{i}", image=f"img/{n}.png") for i, n in enumerate(names)]),
                      tmp_path / "m.yaml")
    f = tmp_path / "video.xml"
    f.write_text(VIDEO.format(size=2))
    new = load_manifest(import_records(load_manifest(m), read_cvat(f, 8), tmp_path / "m2.yaml")[0].path)
    by_id = {fr.id: fr for fr in new.frames}
    np.testing.assert_allclose(by_id["f2"].anchor_boxes(), [[1, 2, 20, 10], [36, 26, 8, 8]])  # frame_000000
    np.testing.assert_allclose(by_id["f0"].anchor_boxes(), [[30, 30, 20, 10]])  # frame_000001
    assert not by_id["f1"].anchors


JOB = """<annotations><version>1.1</version>
  <meta><job><size>2</size><start_frame>10</start_frame><stop_frame>12</stop_frame>
    <frame_filter>step=2</frame_filter></job>
    <original_size><width>64</width><height>48</height></original_size></meta>
  <track id="0" label="gravel"><box frame="10" outside="0" keyframe="1" xtl="1" ytl="2" xbr="21" ybr="12"/></track>
  <track id="1" label="bush"><box frame="12" outside="0" keyframe="1" xtl="30" ytl="30" xbr="50" ybr="40"/></track>
  {extra}
</annotations>"""


def test_video_job_with_start_frame_and_step_numbers_the_tasks_frames(tmp_path: Path, capsys):
    """A job export numbers shapes by the video's frames (start_frame + n * step): frame 10 is the first frame
    of the task, 12 the second; a frame between the steps is one error."""
    m = tiny_manifest(tmp_path)
    f = tmp_path / "job.xml"
    f.write_text(JOB.format(extra=""))
    out = tmp_path / "m2.yaml"
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(f), "--out", str(out)]) == 0
    fa, fb = load_manifest(out).frames
    np.testing.assert_allclose(fa.anchor_boxes(), [[1, 2, 20, 10]])
    np.testing.assert_allclose(fb.anchor_boxes(), [[30, 30, 20, 10]])
    f.write_text(JOB.format(extra='<track id="2" label="x"><box frame="11" keyframe="1" xtl="1" ytl="1" xbr="5" '
                                  'ybr="5"/></track>'))
    assert main(["anchors", "import", "cvat", "--manifest", str(m), "--input", str(f), "--out",
                 str(tmp_path / "m3.yaml")]) == 1
    err = capsys.readouterr().err
    assert "frame 11 is not one of the task's frames (start_frame 10, step 2)" in err and "field 'frame'" in err, err
