"""The own-drive entry points on bad input: ``import rosbag`` (missing, foreign, truncated bags; wrong
topics and types; bad messages and arguments), ``segment`` / ``map`` / ``evaluate`` (broken run folders,
segmentation folders and manifests), ``import folder --colors`` (colour tables and masks). Each is one
``error:`` line naming the file and the field, with nothing written."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from bag_fixtures import write_bag


@pytest.fixture(scope="module")
def bags(tiny_drive, tmp_path_factory):
    man, _ = tiny_drive
    d = tmp_path_factory.mktemp("bags")
    good = write_bag(man, d / "good.bag", ros=1)
    cut = d / "cut.bag"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    (d / "text.bag").write_text("not a bag\n")
    imgs = write_bag(man, d / "images.bag", ros=1, only=("/camera/image",))
    r2 = write_bag(man, d / "r2", ros=2, storage="sqlite3")
    r2cut = d / "r2cut"
    shutil.copytree(r2, r2cut)
    db = next(r2cut.glob("*.db3"))
    db.write_bytes(db.read_bytes()[:4096])
    return {"good": good, "cut": cut, "text": d / "text.bag", "images": imgs, "r2cut": r2cut, "dir": d}


BAG_CASES = [
    ("bag missing", "missing", [], ["nope.bag", "--bag", "not found"]),
    ("not a bag", "text", [], ["text.bag", "--bag", "cannot read"]),
    ("truncated ROS 1 bag", "cut", [], ["cut.bag"]),
    ("truncated ROS 2 db3", "r2cut", [], ["r2cut"]),
    ("image topic absent", "good", ["--image-topic", "/nope"], ["good.bag", "--image-topic", "/nope", "/camera/image"]),
    ("image topic of odometry", "good", ["--image-topic", "/odom"], ["good.bag", "--image-topic", "nav_msgs/msg/Odometry"]),
    ("cloud topic of images", "good", ["--cloud-topic", "/camera/image"], ["good.bag", "--cloud-topic", "PointCloud2"]),
    ("odom topic absent", "good", ["--odom-topic", "/gps"], ["good.bag", "--odom-topic", "/gps"]),
    ("camera info of clouds", "good", ["--camera-info-topic", "/lidar/points"], ["good.bag", "--camera-info-topic"]),
    ("odom and tf", "good", ["--odom-topic", "/odom", "--tf", "base_link"], ["--odom-topic/--tf"]),
    ("tf frame absent", "good", ["--tf", "rover"], ["good.bag", "--tf", "rover"]),
    ("tf without tf messages", "images", ["--tf", "base_link"], ["images.bag", "--tf"]),
    ("rate 0", "good", ["--rate", "0"], ["--rate"]),
    ("rate negative", "good", ["--rate", "-2"], ["--rate"]),
    ("no image topic", "good", ["NOIMG"], ["--image-topic"]),
]


@pytest.mark.parametrize("case,which,extra,names", BAG_CASES, ids=[c[0] for c in BAG_CASES])
def test_rosbag_refused(bags, fault, tmp_path, case, which, extra, names):
    bag = bags["dir"] / "nope.bag" if which == "missing" else bags[which]
    argv = ["import", "rosbag", "--bag", bag, "--out", tmp_path / "imp" / "m.yaml"]
    if "NOIMG" not in extra and "--image-topic" not in extra:
        argv += ["--image-topic", "/camera/image"]
    argv += [e for e in extra if e != "NOIMG"]
    fault.cli_refuses(argv, names, watch=[tmp_path, bags["dir"]], name=f"import rosbag: {case}")


def test_rosbag_bad_messages_refused(tiny_drive, fault, tmp_path):
    """A compressed image whose bytes are no image, an image of another size, a cloud without x."""
    from rosbags.rosbag1 import Writer

    from bag_fixtures import _msgs

    ts, T, ser, header = _msgs(1)
    cases = {
        "compressed garbage": ("sensor_msgs/msg/CompressedImage", [T["sensor_msgs/msg/CompressedImage"](
            header=header(1, "cam"), format="jpeg", data=np.frombuffer(b"xxxx" * 10, np.uint8))]),
        "image sizes differ": ("sensor_msgs/msg/Image", [T["sensor_msgs/msg/Image"](
            header=header(i + 1, "cam"), height=4 + i, width=6, encoding="rgb8", is_bigendian=0, step=18,
            data=np.zeros((4 + i) * 18, np.uint8)) for i in range(2)]),
        "image data short": ("sensor_msgs/msg/Image", [T["sensor_msgs/msg/Image"](
            header=header(1, "cam"), height=4, width=6, encoding="rgb8", is_bigendian=0, step=18,
            data=np.zeros(10, np.uint8))]),
        "unknown encoding": ("sensor_msgs/msg/Image", [T["sensor_msgs/msg/Image"](
            header=header(1, "cam"), height=2, width=2, encoding="32FC1", is_bigendian=0, step=8,
            data=np.zeros(16, np.uint8))]),
    }
    for name, (typ, msgs) in cases.items():
        bag = tmp_path / f"{name.replace(' ', '_')}.bag"
        with Writer(bag) as w:
            c = w.add_connection("/img", typ, typestore=ts)
            for k, msg in enumerate(msgs):
                w.write(c, k + 1, ser(msg, typ))
        fault.cli_refuses(["import", "rosbag", "--bag", bag, "--image-topic", "/img", "--out", tmp_path / "o" / "m.yaml"],
                          [bag.name, "/img", "message"], watch=[tmp_path], name=f"import rosbag: {name}")


@pytest.fixture
def run_copy(tiny_drive, tmp_path):
    man, run = tiny_drive
    dst = tmp_path / "run"
    shutil.copytree(run, dst, ignore=shutil.ignore_patterns("student*"))
    return man, dst


def test_segment_refused(run_copy, fault, tmp_path):
    man, run = run_copy
    out = tmp_path / "seg"
    base = ["segment", "--manifest", man, "--out", out, "--no-progress", "--no-preview"]
    fault.cli_refuses([*base, "--model", tmp_path / "none"], ["none", "--model", "not found"], watch=[tmp_path],
                      name="segment: run folder missing")
    for what, names in (("--frames", ["--frames"]), ("--stride", ["--stride"]), ("--distill-steps", ["--distill-steps"])):
        val = {"--frames": "zzz", "--stride": "0", "--distill-steps": "0"}[what]
        fault.cli_refuses([*base, "--model", run, what, val], names, watch=[tmp_path], name=f"segment: bad {what}")
    c = run / "clusters" / "centres.npz"
    saved = c.read_bytes()
    from offroadlib.method.cluster import save_centres

    save_centres(c, np.ones((3, 5), np.float32))
    fault.cli_refuses([*base, "--model", run], ["centres.npz", "centres", "dimension"], watch=[tmp_path],
                      name="segment: centres of another model")
    c.write_bytes(b"not an npz")
    fault.cli_refuses([*base, "--model", run], ["centres.npz"], watch=[tmp_path], name="segment: centres corrupt")
    c.unlink()
    fault.cli_refuses([*base, "--model", run], ["centres.npz", "--model"], watch=[tmp_path], name="segment: no centres")
    c.write_bytes(saved)
    (run / "model" / "model.json").write_text("{")
    fault.cli_refuses([*base, "--model", run], ["model.json"], watch=[tmp_path], name="segment: model.json corrupt")


def test_segment_folder_refused(tiny_drive, fault, tmp_path):
    man, run = tiny_drive
    out = tmp_path / "seg"
    from offroadlib.cli import main

    assert main(["segment", "--model", str(run), "--manifest", str(man), "--out", str(out), "--no-progress",
                 "--no-preview", "--frames", "0:2", "--distill-steps", "5"]) == 0
    base = ["segment", "--model", run, "--manifest", man, "--out", out, "--no-progress", "--no-preview", "--frames", "0:2"]
    fault.cli_refuses([*base, "--exact"], ["segmentation.json", "settings.path"], watch=[tmp_path],
                      name="segment: folder of another path")
    fault.cli_refuses([*base, "--roi", "full"], ["segmentation.json", "settings.roi"], watch=[tmp_path],
                      name="segment: folder of another ROI")
    (out / "segmentation.json").write_text('{"nothing": 1}')
    fault.cli_refuses(base, ["segmentation.json", "settings"], watch=[tmp_path], name="segment: record without settings")
    (out / "segmentation.json").write_text("[1,")
    fault.cli_refuses(base, ["segmentation.json", "malformed JSON"], watch=[tmp_path], name="segment: record corrupt")


@pytest.fixture(scope="module")
def segmented(tiny_drive, tmp_path_factory):
    from offroadlib.cli import main

    man, run = tiny_drive
    out = tmp_path_factory.mktemp("seg") / "seg"
    assert main(["segment", "--model", str(run), "--manifest", str(man), "--out", str(out), "--no-progress",
                 "--no-preview", "--distill-steps", "5"]) == 0
    return man, out


def _variant(man: Path, tmp: Path, name: str, fn) -> Path:
    doc = yaml.safe_load(man.read_text())
    fn(doc)
    p = man.parent / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_map_refused(segmented, fault, tmp_path):
    man, seg = segmented
    out = tmp_path / "map"
    w = [tmp_path, seg]
    base = ["map", "--out", out, "--no-progress"]
    nok = _variant(man, tmp_path, "nok", lambda d: d["calibration"].pop("K"))
    fault.cli_refuses([*base, "--manifest", nok, "--segmentation", seg], ["nok.yaml", "K", "segmented but not mapped"],
                      watch=w, name="map: no intrinsics")
    noext = _variant(man, tmp_path, "noext", lambda d: d["calibration"].pop("camera_from_vehicle"))
    fault.cli_refuses([*base, "--manifest", noext, "--segmentation", seg], ["noext.yaml", "camera_from_vehicle"],
                      watch=w, name="map: no extrinsics")
    nolidar = _variant(man, tmp_path, "nolidar", lambda d: [f.pop(k, None) for f in d["frames"] for k in ("lidar", "lidar_labels")])
    fault.cli_refuses([*base, "--manifest", nolidar, "--segmentation", seg, "--mode", "lidar"],
                      ["nolidar.yaml", "frames.lidar", "--mode flat"], watch=w, name="map: lidar mode without scans")
    other = _variant(man, tmp_path, "other", lambda d: [f.__setitem__("id", "x" + f["id"]) for f in d["frames"]])
    fault.cli_refuses([*base, "--manifest", other, "--segmentation", seg], ["--segmentation", "segment"],
                      watch=w, name="map: folder of another drive")
    fault.cli_refuses([*base, "--manifest", man, "--segmentation", tmp_path / "empty"], ["segmentation.json"],
                      watch=w, name="map: not a segmentation folder")
    for flag, val in (("--cell", "0"), ("--range", "-1"), ("--pixel-stride", "0"), ("--local-size", "0")):
        fault.cli_refuses([*base, "--manifest", man, "--segmentation", seg, flag, val], [flag], watch=w,
                          name=f"map: bad {flag}")


def test_map_bad_label_files_refused(segmented, fault, tmp_path):
    man, seg0 = segmented
    seg = tmp_path / "seg"
    shutil.copytree(seg0, seg)
    lab = sorted((seg / "labels").glob("*.png"))[0]
    lab.write_bytes(b"\x89PNG broken")
    fault.cli_refuses(["map", "--manifest", man, "--segmentation", seg, "--out", tmp_path / "m", "--no-progress"],
                      [lab.name, "label PNG"], watch=[tmp_path], name="map: label PNG corrupt")
    from offroadlib.inference.segment_drive import write_label_png

    write_label_png(lab, np.zeros((10, 10), np.int64), np.zeros((4, 3), np.uint8))
    fault.cli_refuses(["map", "--manifest", man, "--segmentation", seg, "--out", tmp_path / "m", "--no-progress"],
                      ["labels", "10x10"], watch=[tmp_path], name="map: label PNG of another size")
    rec = json.loads((seg / "segmentation.json").read_text())
    rec["palette"] = []
    (seg / "segmentation.json").write_text(json.dumps(rec))
    fault.cli_refuses(["map", "--manifest", man, "--segmentation", seg, "--out", tmp_path / "m", "--no-progress"],
                      ["segmentation.json", "palette"], watch=[tmp_path], name="map: record without palette")


def test_evaluate_refused(tiny_drive, fault, tmp_path):
    man, run = tiny_drive
    bare = _variant(man, tmp_path, "bare", lambda d: [f.pop(k, None) for f in d["frames"] for k in ("anchors", "mask")])
    fault.cli_refuses(["evaluate", "--model", run, "--manifest", bare], ["bare.yaml", "--split", "nothing to score"],
                      watch=[tmp_path], name="evaluate: nothing to score")
    fault.cli_refuses(["evaluate", "--model", run, "--manifest", man, "--split", "nope"], ["--split"],
                      watch=[tmp_path], name="evaluate: unknown split")
    fault.cli_refuses(["evaluate", "--model", tmp_path / "none", "--manifest", man], ["none", "--model"],
                      watch=[tmp_path], name="evaluate: run folder missing")


def test_colour_masks_refused(fault, tmp_path):
    from offroadlib.io import write_png

    write_png(tmp_path / "img" / "a.png", np.zeros((8, 8, 3), np.uint8))
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[:4] = (9, 9, 9)
    write_png(tmp_path / "masks" / "a.png", rgb)
    tables = {"no columns": "a,b\n1,2\n", "bad number": "id,name,r,g,b\nx,road,1,2,3\n",
              "duplicate colour": "id,name,r,g,b\n0,a,0,0,0\n1,b,0,0,0\n", "unknown colour": "id,name,r,g,b\n0,a,0,0,0\n"}
    fields = {"no columns": "header", "bad number": "line 2", "duplicate colour": "colour", "unknown colour": "--colors"}
    for name, text in tables.items():
        t = tmp_path / f"{name.replace(' ', '_')}.csv"
        t.write_text(text)
        argv = ["import", "folder", "--root", tmp_path / "img", "--masks", tmp_path / "masks", "--colors", t,
                "--out", tmp_path / "o" / "m.yaml"]
        names = [("a.png" if name == "unknown colour" else t.name), fields[name]]
        fault.cli_refuses(argv, names, watch=[tmp_path], name=f"import folder --colors: {name}")
    fault.cli_refuses(["import", "folder", "--root", tmp_path / "img", "--colors", tmp_path / "no_columns.csv",
                       "--out", tmp_path / "o" / "m.yaml"], ["--colors", "--masks"], watch=[tmp_path],
                      name="import folder --colors: without --masks")
    fault.cli_refuses(["import", "folder", "--root", tmp_path / "img", "--masks", tmp_path / "masks", "--colors",
                       tmp_path / "none.csv", "--out", tmp_path / "o" / "m.yaml"], ["none.csv", "--colors"],
                      watch=[tmp_path], name="import folder --colors: table missing")


def test_manifest_source_refused(dataset, fault):
    from offroadlib.data.manifest import load_manifest

    from .faultkit import read_doc, write_doc

    doc = read_doc(dataset)
    doc["frames"][0]["source"] = [1, 2]
    write_doc(dataset, doc)
    fault.refuses(lambda: load_manifest(dataset), ["manifest.yaml", "frame '000000'", "source"],
                  watch=[dataset.parent], name="manifest: source not a string")
