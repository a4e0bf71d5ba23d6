"""Manifest schema: round trip, every validation error by message, readers."""
from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import load_manifest, save_manifest
from offroadlib.data.scans import read_lidar

W, H = 64, 36
RNG = np.random.default_rng(0)


def _base(tmp: Path) -> dict:
    (tmp / "img").mkdir()
    write_png(tmp / "img" / "f0.png", RNG.integers(0, 255, (H, W, 3), dtype=np.uint8))
    write_png(tmp / "img" / "f1.png", RNG.integers(0, 255, (H, W, 3), dtype=np.uint8))
    write_png(tmp / "img" / "m0.png", (np.arange(W)[None, :].repeat(H, 0) // 16).astype(np.uint8))
    RNG.standard_normal((100, 4)).astype(np.float32).tofile(tmp / "scan.bin")
    np.arange(100, dtype=np.uint32).tofile(tmp / "scan.label")
    def eye():
        return np.eye(4).tolist()

    return {
        "dataset": "test",
        "subset": "A",
        "calibration": {"image_size": [W, H], "K": [[50, 0, 32], [0, 50, 18], [0, 0, 1]],
                        "camera_from_vehicle": eye(), "lidar_from_vehicle": eye()},
        "classes": [{"id": 0, "name": "road", "color": [128, 128, 128]}, {"id": 1, "name": "grass", "color": [0, 200, 0]}],
        "frames": [
            {"id": "f0", "image": "img/f0.png", "split": "train", "mask": "img/m0.png",
             "pose": {"position": [1, 2, 3], "quaternion": [1, 0, 0, 0]},
             "lidar": "scan.bin", "lidar_labels": "scan.label",
             "anchors": [{"box": [0, 0, 8, 8], "label": 0}, {"box": [40, 20, 8, 8], "label": 1}]},
            {"id": "f1", "image": "img/f1.png", "pose": {"matrix": eye()}},
        ],
    }


def _write(tmp: Path, data: dict) -> Path:
    p = tmp / "manifest.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _err(tmp: Path, data: dict) -> str:
    with pytest.raises(OffroadError) as ei:
        load_manifest(_write(tmp, data))
    return str(ei.value)


def test_round_trip(tmp_path):
    m = load_manifest(_write(tmp_path, _base(tmp_path)))
    assert [f.id for f in m.frames] == ["f0", "f1"]
    out = save_manifest(m, tmp_path / "copy.yaml")
    m2 = load_manifest(out)
    assert m2.model_dump() == m.model_dump()
    f0 = m2.frames[0]
    np.testing.assert_array_equal(f0.anchor_boxes(), [[0, 0, 8, 8], [40, 20, 8, 8]])
    np.testing.assert_array_equal(f0.anchor_labels(), [0, 1])
    assert m2.load_image(f0).shape == (H, W, 3)
    assert m2.load_mask(f0).max() == 3
    pts = m2.load_lidar(f0)
    assert pts.shape == (100, 4) and pts.dtype == np.float32
    np.testing.assert_array_equal(m2.load_lidar_labels(f0, len(pts)), np.arange(100))
    np.testing.assert_allclose(m2.pose(f0)[:3, 3], [1, 2, 3])
    assert m2.frames[1].split is None and m2.frames_with_anchors("train") == [m2.frames[0]]
    assert len(m2.data_hash()) == 64


def test_quaternion_to_matrix_rotates_about_z(tmp_path):
    d = _base(tmp_path)
    c, s = float(np.cos(np.pi / 4)), float(np.sin(np.pi / 4))
    d["frames"][0]["pose"] = {"position": [0, 0, 0], "quaternion": [c, 0, 0, s]}  # 90 deg about z
    m = load_manifest(_write(tmp_path, d))
    np.testing.assert_allclose(m.pose(m.frames[0])[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)


@pytest.mark.parametrize("mutate, expect", [
    (lambda d: d["frames"][0].update(image="img/nope.png"), "frame 'f0', field 'image': file not found"),
    (lambda d: d["frames"][0]["anchors"][0].update(box=[60, 0, 8, 8]), "frame 'f0', field 'anchors[0].box': box [x, y, w, h] = [60.0, 0.0, 8.0, 8.0] leaves the 64x36 image"),
    (lambda d: d["frames"][0]["anchors"][0].update(box=[0, 0, 0, 8]), "frame 'f0', field 'anchors[0].box': box [x, y, w, h] must have positive width"),
    (lambda d: d["frames"][0]["pose"].update(quaternion=[1, 0, 0, 0.1]), "frame 'f0', field 'pose': quaternion [w, x, y, z] must be unit, has norm 1.004988"),
    (lambda d: d["frames"][0]["pose"].update(position=[float("nan"), 0, 0]), "frame 'f0', field 'pose': pose position has non-finite entries"),
    (lambda d: d["frames"][1]["pose"].update(matrix=np.diag([2.0, 1, 1, 1]).tolist()), "frame 'f1', field 'pose': pose matrix is not rigid"),
    (lambda d: d["frames"][1]["pose"]["matrix"][0].__setitem__(3, float("inf")), "frame 'f1', field 'pose': pose matrix has non-finite entries"),
    (lambda d: d["calibration"].update(lidar_from_vehicle=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]), "field 'calibration.lidar_from_vehicle': lidar_from_vehicle is not rigid"),
    (lambda d: d["frames"][0].update(lidar="scan.xyz"), "frame 'f0', field 'lidar': unknown LiDAR format '.xyz'"),
    (lambda d: d["frames"][0].update(image="../outside.png"), "frame 'f0', field 'image': path '../outside.png' escapes the manifest's folder"),
    (lambda d: d["frames"][0].update(image="/etc/passwd"), "frame 'f0', field 'image': absolute path '/etc/passwd' not allowed"),
    (lambda d: d["frames"][1].update(id="f0"), "frames[1], field 'id': duplicate frame id"),
    (lambda d: d["frames"][0].update(colour="red"), "frame 'f0', field 'colour': Extra inputs are not permitted"),
    (lambda d: d["frames"][0].pop("image"), "frame 'f0', field 'image': Field required"),
    (lambda d: d["frames"][0]["anchors"][0].update(label="x"), "frame 'f0', field 'anchors[0].label': Input should be a valid integer"),
    (lambda d: d.update(frames=[]), "field 'frames': manifest has no frames"),
    (lambda d: d["calibration"].update(K=[[1, 0], [0, 1]]), "field 'calibration.K': K must be a finite 3x3 matrix"),
    (lambda d: d.update(version=2), "field 'version': unsupported manifest version 2"),
])
def test_validation_errors(tmp_path, mutate, expect):
    d = _base(tmp_path)
    mutate(d)
    msg = _err(tmp_path, d)
    assert str(tmp_path / "manifest.yaml") in msg
    assert expect in msg, msg


def test_symlink_out_of_folder_refused(tmp_path):
    d = _base(tmp_path)
    outside = tmp_path.parent / f"{tmp_path.name}_outside.png"
    write_png(outside, np.zeros((H, W, 3), np.uint8))
    os.symlink(outside, tmp_path / "img" / "link.png")
    d["frames"][0]["image"] = "img/link.png"
    assert "escapes the manifest's folder" in _err(tmp_path, d)


def test_malformed_yaml_names_line(tmp_path):
    p = tmp_path / "manifest.yaml"
    p.write_text("dataset: x\nframes: [\n")
    with pytest.raises(OffroadError, match=r"manifest.yaml: line 3: malformed YAML"):
        load_manifest(p)


def test_single_label_frame_loads_but_is_unusable(tmp_path):
    d = _base(tmp_path)
    d["frames"][0]["anchors"][1]["label"] = 0
    m = load_manifest(_write(tmp_path, d))
    assert [f.id for f in m.unusable_frames()] == ["f0"]


def test_lidar_wrong_length(tmp_path):
    p = tmp_path / "bad.bin"
    p.write_bytes(b"\0" * 17)
    with pytest.raises(OffroadError, match="not a multiple of 16"):
        read_lidar(p, "frame 'x'")


def test_image_size_mismatch(tmp_path):
    d = _base(tmp_path)
    d["calibration"]["image_size"] = [W, H + 1]
    m = load_manifest(_write(tmp_path, d))
    with pytest.raises(OffroadError, match="image is 64x36, calibration.image_size says 64x37"):
        m.load_image(m.frames[0])


def test_validate_cli(tmp_path):
    good = _write(tmp_path, _base(tmp_path))
    r = subprocess.run([sys.executable, "-m", "offroadlib", "validate", str(good)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "frames     2" in r.stdout and "anchors    2 on 1 frames" in r.stdout
    bad = copy.deepcopy(_base(tmp_path / "b" if (tmp_path / "b").mkdir() is None else tmp_path))
    bad["frames"][0]["image"] = "missing.png"
    r = subprocess.run([sys.executable, "-m", "offroadlib", "validate", str(_write(tmp_path / "b", bad))],
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("error: ") and "field 'image': file not found" in r.stderr
