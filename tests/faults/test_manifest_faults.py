"""Manifest loading and the manifest's readers fed with bad input of every kind.

Each case breaks one thing in a tiny valid dataset (``faultkit.make_dataset``) and asserts one
OffroadError naming the file and the field, with nothing under the dataset folder touched.
"""
from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .faultkit import H, W, read_doc, write_doc
from offroadlib.data.manifest import load_manifest

NAN, INF = float("nan"), float("inf")


def _set(doc, path, value):
    keys = path.split(".")
    node = doc
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def _del(doc, path):
    keys = path.split(".")
    node = doc
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    del node[keys[-1]]


DELETE = object()
F0 = "frames.0"
# (case name, dotted path, new value or DELETE, names the message must contain)
SCHEMA_CASES = [
    ("missing dataset", "dataset", DELETE, ["dataset"]),
    ("missing calibration", "calibration", DELETE, ["calibration"]),
    ("missing image_size", "calibration.image_size", DELETE, ["calibration.image_size"]),
    ("missing frames", "frames", DELETE, ["frames"]),
    ("missing frame image", f"{F0}.image", DELETE, ["frame '000000'", "image"]),
    ("missing frame id", f"{F0}.id", DELETE, ["frames[0]", "id"]),
    ("missing anchor label", f"{F0}.anchors.0.label", DELETE, ["frame '000000'", "anchors[0].label"]),
    ("missing anchor box", f"{F0}.anchors.1.box", DELETE, ["frame '000000'", "anchors[1].box"]),
    ("missing quaternion", f"{F0}.pose.quaternion", DELETE, ["frame '000000'", "pose"]),
    ("extra top-level field", "colour", "red", ["colour"]),
    ("extra frame field", f"{F0}.imgae", "x.png", ["frame '000000'", "imgae"]),
    ("extra anchor field", f"{F0}.anchors.0.lable", 3, ["anchors[0].lable"]),
    ("extra calibration field", "calibration.fx", 10, ["calibration.fx"]),
    ("frames not a list", "frames", "abc", ["frames"]),
    ("image_size a string", "calibration.image_size", "big", ["calibration.image_size"]),
    ("image_size three numbers", "calibration.image_size", [16, 12, 3], ["calibration.image_size"]),
    ("image_size negative", "calibration.image_size", [-16, 12], ["calibration.image_size"]),
    ("timestamp a word", f"{F0}.timestamp", "noon", ["frame '000000'", "timestamp"]),
    ("box a string", f"{F0}.anchors.0.box", "x", ["anchors[0].box"]),
    ("box three numbers", f"{F0}.anchors.0.box", [0, 0, 4], ["anchors[0].box"]),
    ("label a word", f"{F0}.anchors.0.label", "grass", ["anchors[0].label"]),
    ("label a float", f"{F0}.anchors.0.label", 0.5, ["anchors[0].label"]),
    ("unknown split", f"{F0}.split", "holdout", ["frame '000000'", "split"]),
    ("version a word", "version", "one", ["version"]),
    ("version 2", "version", 2, ["version"]),
    ("colour out of range", "classes.0.color", [300, 0, 0], ["classes[0].color"]),
    ("negative class id", "classes.0.id", -1, ["classes[0].id"]),
    ("image path an int list", f"{F0}.image", [1, 2], ["frame '000000'", "image"]),
    ("pose a list", f"{F0}.pose", [1, 2], ["frame '000000'", "pose"]),
    ("ignore_ids a word", "ignore_ids", "void", ["ignore_ids"]),
    ("frame id null", f"{F0}.id", None, ["id"]),
    ("frame a string", F0, "000000.png", ["frames[0]"]),
    ("anchors a mapping", f"{F0}.anchors", {"box": [0, 0, 4, 4]}, ["anchors"]),
    # numbers
    ("NaN in pose position", f"{F0}.pose.position", [NAN, 0.0, 0.0], ["frame '000000'", "pose", "non-finite"]),
    ("inf in quaternion", f"{F0}.pose.quaternion", [INF, 0.0, 0.0, 0.0], ["frame '000000'", "pose", "non-finite"]),
    ("non-unit quaternion", f"{F0}.pose.quaternion", [1.0, 1.0, 0.0, 0.0], ["frame '000000'", "pose", "unit"]),
    ("zero quaternion", f"{F0}.pose.quaternion", [0.0, 0.0, 0.0, 0.0], ["frame '000000'", "pose", "unit"]),
    ("pose matrix scaled", f"{F0}.pose", {"matrix": np.diag([2.0, 2.0, 2.0, 1.0]).tolist()}, ["frame '000000'", "pose", "rigid"]),
    ("pose matrix NaN", f"{F0}.pose", {"matrix": [[NAN] * 4] * 4}, ["frame '000000'", "pose", "non-finite"]),
    ("pose matrix 3x3", f"{F0}.pose", {"matrix": np.eye(3).tolist()}, ["frame '000000'", "pose", "4x4"]),
    ("pose matrix and quaternion", f"{F0}.pose.matrix", np.eye(4).tolist(), ["frame '000000'", "pose", "not both"]),
    ("camera_from_vehicle sheared", "calibration.camera_from_vehicle",
     [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], ["calibration.camera_from_vehicle", "rigid"]),
    ("camera_from_vehicle reflection", "calibration.camera_from_vehicle",
     [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], ["calibration.camera_from_vehicle", "rigid"]),
    ("lidar_from_vehicle bad last row", "calibration.lidar_from_vehicle",
     [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], ["calibration.lidar_from_vehicle", "last row"]),
    ("lidar_from_vehicle inf", "calibration.lidar_from_vehicle",
     [[INF, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], ["calibration.lidar_from_vehicle", "non-finite"]),
    ("K zero focal", "calibration.K", [[0, 0, 8], [0, 10, 6], [0, 0, 1]], ["calibration.K"]),
    ("K NaN", "calibration.K", [[NAN, 0, 8], [0, 10, 6], [0, 0, 1]], ["calibration.K"]),
    ("K 2x2", "calibration.K", [[10, 0], [0, 10]], ["calibration.K"]),
    ("distortion 3 values", "calibration.distortion", [0.1, 0.0, 0.0], ["calibration.distortion"]),
    ("distortion model unknown", "calibration.distortion_model", "kannala_brandt8", ["calibration.distortion_model"]),
    ("fisheye with 5 values", "calibration.distortion_model", "equidistant", ["calibration", "equidistant", "4"]),
    ("box off the image", f"{F0}.anchors.1.box", [14, 10, 4, 4], ["frame '000000'", "anchors[1].box", "leaves"]),
    ("box negative corner", f"{F0}.anchors.0.box", [-2, 0, 4, 4], ["frame '000000'", "anchors[0].box", "leaves"]),
    ("box zero size", f"{F0}.anchors.0.box", [0, 0, 0, 4], ["frame '000000'", "anchors[0].box", "positive"]),
    ("box negative size", f"{F0}.anchors.0.box", [4, 4, -2, 2], ["frame '000000'", "anchors[0].box", "positive"]),
    ("box NaN", f"{F0}.anchors.0.box", [NAN, 0, 4, 4], ["frame '000000'", "anchors[0].box", "non-finite"]),
    ("box inf size", f"{F0}.anchors.0.box", [0, 0, INF, 4], ["frame '000000'", "anchors[0].box"]),
    ("gt map resolution 0", "ground_truth_map", {"path": "images/000000.png", "origin": [0, 0], "resolution": 0},
     ["ground_truth_map.resolution"]),
    ("depth scale negative", f"{F0}.depth", {"path": "images/000000.png", "scale": -1}, ["frame '000000'", "depth.scale"]),
    ("timestamp NaN", f"{F0}.timestamp", NAN, ["frame '000000'", "timestamp"]),
    ("timestamp inf", f"{F0}.timestamp", INF, ["frame '000000'", "timestamp"]),
    ("gt map origin NaN", "ground_truth_map", {"path": "images/000000.png", "origin": [NAN, 0], "resolution": 0.1},
     ["ground_truth_map.origin"]),
    ("gt map resolution inf", "ground_truth_map", {"path": "images/000000.png", "origin": [0, 0], "resolution": INF},
     ["ground_truth_map.resolution"]),
    ("depth scale inf", f"{F0}.depth", {"path": "images/000000.png", "scale": INF}, ["frame '000000'", "depth.scale"]),
    # files and paths
    ("image file missing", f"{F0}.image", "images/nope.png", ["frame '000000'", "image", "not found"]),
    ("mask file missing", f"{F0}.mask", "masks/nope.png", ["frame '000000'", "mask", "not found"]),
    ("lidar file missing", f"{F0}.lidar", "lidar/nope.bin", ["frame '000000'", "lidar", "not found"]),
    ("labels file missing", f"{F0}.lidar_labels", "lidar/nope.label", ["frame '000000'", "lidar_labels", "not found"]),
    ("unknown lidar format", f"{F0}.lidar", "lidar/000000.xyz", ["frame '000000'", "lidar", "format"]),
    ("unknown label format", f"{F0}.lidar_labels", "lidar/000000.txt", ["frame '000000'", "lidar_labels", "format"]),
    ("image path escapes", f"{F0}.image", "../outside.png", ["frame '000000'", "image", "escapes"]),
    ("mask path escapes deeply", f"{F0}.mask", "masks/../../outside.png", ["frame '000000'", "mask", "escapes"]),
    ("absolute image path", f"{F0}.image", "ABSOLUTE", ["frame '000000'", "image", "absolute"]),
    ("symlink out of the folder", f"{F0}.image", "images/link.png", ["frame '000000'", "image", "escapes"]),
    ("gt map escapes", "ground_truth_map", {"path": "../outside.png", "origin": [0, 0], "resolution": 0.1},
     ["ground_truth_map", "escapes"]),
    ("image path a folder", f"{F0}.image", "images", ["frame '000000'", "image"]),
    # structure
    ("duplicate frame id", "frames.1.id", "000000", ["frames[1]", "id", "duplicate"]),
    ("duplicate frame id as int", "frames.1.id", 0, None),  # '0' != '000000': valid, see test below
    ("empty frames", "frames", [], ["frames", "no frames"]),
    ("labels without lidar", f"{F0}.lidar", DELETE, ["frame '000000'", "lidar_labels"]),
]
SCHEMA_CASES = [c for c in SCHEMA_CASES if hasattr(c, "marks") or c[3] is not None]


def case_ids(cases):
    return [c.values[0] if hasattr(c, "marks") else c[0] for c in cases]


_ids = case_ids(SCHEMA_CASES)


def _prepare_paths(ds: Path, value):
    outside = ds.parent / "outside.png"
    outside.write_bytes((ds / "images" / "000000.png").read_bytes())
    link = ds / "images" / "link.png"
    if not link.exists():
        os.symlink(outside, link)
    return str(outside) if value == "ABSOLUTE" else value


@pytest.mark.parametrize("case,path,value,names", SCHEMA_CASES, ids=_ids)
def test_schema_fault_refused(dataset, fault, case, path, value, names):
    ds = dataset.parent
    doc = read_doc(dataset)
    value = _prepare_paths(ds, value)
    if value is DELETE:
        _del(doc, path)
    else:
        _set(doc, path, copy.deepcopy(value))
    write_doc(dataset, doc)
    fault.refuses(lambda: load_manifest(dataset), ["manifest.yaml", *names], watch=[ds.parent], name=case)


TEXT_CASES = [
    ("malformed YAML", "version: 1\ndataset: [unclosed\nframes: {\n", ["manifest.yaml", "line", "malformed YAML"]),
    ("tab-indented YAML", "version: 1\n\tdataset: x\n", ["manifest.yaml", "malformed YAML"]),
    ("not a mapping", "- a\n- b\n", ["manifest.yaml", "mapping"]),
    ("empty file", "", ["manifest.yaml", "mapping"]),
    ("a bare scalar", "42\n", ["manifest.yaml", "mapping"]),
    ("python tag (unsafe YAML)", "!!python/object/apply:os.system ['touch PWNED']\n", ["manifest.yaml", "malformed YAML"]),
    ("python/name tag", "dataset: !!python/name:os.system\n", ["manifest.yaml", "malformed YAML"]),
]


@pytest.mark.parametrize("case,text,names", TEXT_CASES, ids=[c[0] for c in TEXT_CASES])
def test_malformed_text_refused(dataset, fault, case, text, names, monkeypatch):
    monkeypatch.chdir(dataset.parent)
    dataset.write_text(text)
    fault.refuses(lambda: load_manifest(dataset), names, watch=[dataset.parent.parent], name=case)
    assert not (dataset.parent / "PWNED").exists()


def test_binary_and_missing_manifest_refused(dataset, fault, tmp_path):
    dataset.write_bytes(b"\xff\xfe\x00\x81garbage")
    fault.refuses(lambda: load_manifest(dataset), ["manifest.yaml", "cannot read"], watch=[tmp_path], name="binary")
    fault.refuses(lambda: load_manifest(tmp_path / "nope.yaml"), ["nope.yaml", "not found"], watch=[tmp_path],
                  name="missing manifest")
    fault.refuses(lambda: load_manifest(tmp_path), [str(tmp_path)], watch=[tmp_path], name="a folder")


def test_int_frame_ids_are_strings_and_distinct(dataset):
    """The control for the duplicate case: an int id becomes a string, '0' and '000000' differ."""
    doc = read_doc(dataset)
    doc["frames"][1]["id"] = 0
    write_doc(dataset, doc)
    assert [f.id for f in load_manifest(dataset).frames] == ["000000", "0"]


# --- readers ----------------------------------------------------------------------------------------
def _png_bytes(arr) -> bytes:
    import io

    import imageio.v3 as iio

    return iio.imwrite("<bytes>", arr, extension=".png")


READER_CASES = [
    # (name, file to overwrite, bytes or callable(path), reader, names)
    ("truncated image", "images/000000.png", lambda p: p.write_bytes(p.read_bytes()[:40]), "image", ["000000.png", "image"]),
    ("image is text", "images/000000.png", lambda p: p.write_text("not a png"), "image", ["000000.png", "image"]),
    ("mask is text", "masks/000000.png", lambda p: p.write_text("not a png"), "mask", ["000000.png", "mask"]),
    ("image wrong size", "images/000000.png", lambda p: p.write_bytes(_png_bytes(np.zeros((8, 8, 3), np.uint8))),
     "image", ["frame '000000'", "image", "8x8"]),
    ("image float tiff", "images/000000.png",
     lambda p: p.write_bytes(_png_bytes(np.zeros((H, W, 2), np.uint8))), "image", ["000000.png", "image"]),
    ("truncated mask", "masks/000000.png", lambda p: p.write_bytes(p.read_bytes()[:30]), "mask", ["000000.png", "mask"]),
    ("mask wrong size", "masks/000000.png", lambda p: p.write_bytes(_png_bytes(np.zeros((H, W + 1), np.uint8))),
     "mask", ["frame '000000'", "mask", "17x12"]),
    ("mask in colour", "masks/000000.png",
     lambda p: p.write_bytes(_png_bytes(np.dstack([np.zeros((H, W), np.uint8), np.ones((H, W), np.uint8),
                                                   np.zeros((H, W), np.uint8)]))), "mask", ["000000.png", "mask"]),
    ("lidar 17 bytes", "lidar/000000.bin", lambda p: p.write_bytes(b"\0" * 17), "lidar", ["000000.bin", "lidar", "16"]),
    ("lidar bin NaN", "lidar/000000.bin",
     lambda p: np.array([[NAN, 0, 0, 1], [1, 2, 3, 4]], np.float32).tofile(p), "lidar", ["000000.bin", "lidar", "non-finite"]),
    ("lidar bin inf", "lidar/000000.bin",
     lambda p: np.array([[1, INF, 0, 1]], np.float32).tofile(p), "lidar", ["000000.bin", "lidar", "non-finite"]),
]


def _npy(arr, allow_pickle=False):
    def w(p):
        with open(p, "wb") as fh:
            np.save(fh, arr, allow_pickle=allow_pickle)
    return w


NPY_CASES = [
    ("lidar npy (N, 2)", "lidar/000000.npy", "lidar", _npy(np.zeros((5, 2), np.float32)), ["000000.npy", "lidar", "(N, 3+)"]),
    ("lidar npy 1-D", "lidar/000000.npy", "lidar", _npy(np.zeros(5, np.float32)), ["000000.npy", "lidar"]),
    ("lidar npy pickled objects", "lidar/000000.npy", "lidar",
     _npy(np.array([{"a": 1}, None], dtype=object), allow_pickle=True), ["000000.npy", "lidar"]),
    ("lidar npy NaN", "lidar/000000.npy", "lidar", _npy(np.full((3, 3), NAN, np.float32)), ["000000.npy", "non-finite"]),
    ("lidar npy truncated", "lidar/000000.npy", "lidar", lambda p: (_npy(np.zeros((50, 4)))(p), p.write_bytes(p.read_bytes()[:100])),
     ["000000.npy", "lidar"]),
    ("lidar ply garbage", "lidar/000000.ply", "lidar", lambda p: p.write_text("ply\nformat nonsense\n"), ["000000.ply", "lidar"]),
    ("lidar pcd garbage", "lidar/000000.pcd", "lidar", lambda p: p.write_bytes(b"\x00\x01garbage" * 10), ["000000.pcd", "lidar"]),
    ("labels 5 bytes", "lidar/000000.label", "lidar_labels", lambda p: p.write_bytes(b"\0" * 5), ["000000.label", "lidar_labels"]),
    ("labels npy float", "lidar/000000.npy", "lidar_labels", _npy(np.zeros(10, np.float32)), ["000000.npy", "lidar_labels"]),
    ("labels npy 2-D", "lidar/000000.npy", "lidar_labels", _npy(np.zeros((10, 2), np.int32)), ["000000.npy", "lidar_labels"]),
]


@pytest.mark.parametrize("case,rel,write,reader,names", READER_CASES,
                         ids=case_ids(READER_CASES))
def test_reader_fault_refused(dataset, fault, case, rel, write, reader, names):
    m = load_manifest(dataset)
    write(dataset.parent / rel)
    fn = {"image": m.load_image, "mask": m.load_mask, "lidar": m.load_lidar}[reader]
    fault.refuses(lambda: fn(m.frames[0]), names, watch=[dataset.parent], name=case)


@pytest.mark.parametrize("case,rel,field,write,names", NPY_CASES, ids=[c[0] for c in NPY_CASES])
def test_lidar_format_fault_refused(dataset, fault, case, rel, field, write, names):
    doc = read_doc(dataset)
    p = dataset.parent / rel
    write(p)
    doc["frames"][0][field] = rel
    if field == "lidar_labels" and rel.endswith(".npy"):
        doc["frames"][0]["lidar"] = "lidar/000000.bin"
    write_doc(dataset, doc)
    m = load_manifest(dataset)
    fn = m.load_lidar if field == "lidar" else m.load_lidar_labels
    fault.refuses(lambda: fn(m.frames[0]), names, watch=[dataset.parent], name=case)


def test_label_count_mismatch_and_missing_modalities(dataset, fault):
    doc = read_doc(dataset)
    for k in ("mask", "lidar", "lidar_labels", "pose"):
        doc["frames"][1].pop(k)
    write_doc(dataset, doc)
    m = load_manifest(dataset)
    f0, f1 = m.frames
    w = [dataset.parent]
    fault.refuses(lambda: m.load_lidar_labels(f0, n_points=11), ["frame '000000'", "lidar_labels", "10 labels for 11"],
                  watch=w, name="label count mismatch")
    fault.refuses(lambda: m.load_mask(f1), ["frame '000001'", "mask"], watch=w, name="no mask")
    fault.refuses(lambda: m.load_lidar(f1), ["frame '000001'", "lidar"], watch=w, name="no lidar")
    fault.refuses(lambda: m.pose(f1), ["frame '000001'", "pose"], watch=w, name="no pose")
    fault.refuses(lambda: m.load_depth(f1), ["frame '000001'", "depth"], watch=w, name="no depth")
    fault.refuses(lambda: m.frame("nope"), ["manifest.yaml", "nope"], watch=w, name="unknown frame id")


def test_depth_faults(dataset, fault):
    doc = read_doc(dataset)
    d = dataset.parent / "depth.png"
    d.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    doc["frames"][0]["depth"] = {"path": "depth.png", "scale": 256.0}
    doc["frames"][1]["depth"] = {"path": "images/000001.png", "scale": 256.0}  # an RGB image, not a range map
    write_doc(dataset, doc)
    m = load_manifest(dataset)
    fault.refuses(lambda: m.load_depth(m.frames[0]), ["frame '000000'", "depth"], watch=[dataset.parent],
                  name="truncated depth")
    fault.refuses(lambda: m.load_depth(m.frames[1]), ["frame '000001'", "depth", "(H, W)"], watch=[dataset.parent],
                  name="depth in colour")


# --- generated manifests ---------------------------------------------------------------------------
REQUIRED = ["dataset", "calibration", "calibration.image_size", "frames", "frames.0.id", "frames.0.image",
            "frames.1.image", "frames.0.anchors.0.box", "frames.0.anchors.1.label", "frames.1.pose.position",
            "classes.0.name", "classes.1.color"]
# fields and values of the wrong type for them
SWAPS = {
    "dataset": [[1, 2], {"a": 1}], "calibration": ["cal", 3, []], "calibration.image_size": ["16x12", [16], [1.5, 2.5]],
    "frames": ["f", 3, {"id": "x"}], "frames.0.id": [[1], {"a": 1}], "frames.0.image": [3, [1], None],
    "frames.1.split": ["dev", 1], "frames.0.timestamp": ["t", [1]], "frames.0.anchors": ["a", 5, {"a": 1}],
    "frames.0.anchors.0.box": ["b", [1, 2], [0, 0, "w", 4]], "frames.0.anchors.0.label": ["x", 1.5, None],
    "frames.1.pose": ["p", [1, 2, 3]], "frames.1.pose.quaternion": [[1, 0, 0], "q"], "frames.0.lidar": [5, ["a"]],
    "classes": ["c", {"id": 0}], "classes.0.id": ["zero", -3], "ignore_ids": ["x", {"a": 1}], "version": ["v", 1.5, 0],
}
NAN_TARGETS = ["frames.0.pose.position.1", "frames.1.pose.quaternion.0", "frames.0.anchors.0.box.2",
               "frames.1.anchors.1.box.0", "calibration.K.0.2", "calibration.camera_from_vehicle.1.3",
               "calibration.lidar_from_vehicle.0.0"]

mutation = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(REQUIRED), st.none()),
    st.sampled_from(sorted(SWAPS)).flatmap(lambda k: st.tuples(st.just("swap"), st.just(k), st.sampled_from(SWAPS[k]))),
    st.tuples(st.just("nan"), st.sampled_from(NAN_TARGETS), st.sampled_from([NAN, INF, -INF])),
)


def _field_words(path: str) -> list[str]:
    """What the message must name: the last non-index key of the mutated path."""
    keys = [k for k in path.split(".") if not k.isdigit()]
    return [keys[-1]]


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(muts=st.lists(mutation, min_size=1, max_size=3))
def test_generated_manifests_refused(dataset, fault, muts):
    """Random deletions of required fields, type swaps and NaN/inf injections: every one is refused
    with an OffroadError naming the manifest; a single mutation's message also names its field."""
    doc = read_doc(dataset)
    for kind, path, value in muts:
        try:
            if kind == "delete":
                _del(doc, path)
            else:
                _set(doc, path, copy.deepcopy(value))
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or retyped the parent
            pass
    target = dataset.with_name("generated.yaml")
    write_doc(target, doc)
    names = ["generated.yaml"] + (_field_words(muts[0][1]) if len(muts) == 1 else [])
    fault.refuses(lambda: load_manifest(target), names, watch=[dataset.parent], name=f"generated {muts}")
