"""RELLIS-3D adapter: example frame (projection check), sequence layout with poses, errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.rellis3d import LIDAR_FROM_VEHICLE, RELLIS_DISTORTION, import_rellis3d, load_ontology
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import load_manifest

from conftest import shared_data

TF = """os1_cloud_node-pylon_camera_node:
  q: {w: -0.50507811, x: 0.51206185, y: 0.49024953, z: -0.49228464}
  t: {x: -0.13165462, y: 0.03870398, z: -0.17253834}
"""


def _project(m, f):
    """In-image points: (pixel label, point label) pairs, and vehicle x of those points."""
    pts = m.load_lidar(f)
    lab = m.load_lidar_labels(f, len(pts))
    cal = m.calibration
    veh_from_lidar = np.linalg.inv(cal.transform("lidar_from_vehicle"))
    pv = (veh_from_lidar @ np.c_[pts[:, :3], np.ones(len(pts))].T)
    pc = cal.transform("camera_from_vehicle") @ pv
    z = pc[2]
    uv = (cal.K_array() @ pc[:3])[:2] / np.where(z > 0, z, 1)
    u, v = np.round(uv).astype(int)
    ok = (z > 0.5) & (u >= 0) & (v >= 0) & (u < cal.width) & (v < cal.height)
    mask = m.load_mask(f)
    return mask[v[ok], u[ok]], lab[ok], pv[0, ok]


def test_shared_example_frame_projects_onto_its_labels(tmp_path: Path, capsys):
    root = shared_data("rellis3d_example")
    out = tmp_path / "rl.yaml"
    assert main(["import", "rellis3d", "--root", str(root), "--out", str(out)]) == 0
    assert main(["validate", str(out), "--images"]) == 0
    assert "lidar_labels 1/1" in capsys.readouterr().out
    m = load_manifest(out)
    f = m.frames[0]
    assert f.id == "rellis3d_example_000104" and f.timestamp == pytest.approx(1581624663.149)
    assert m.calibration.distortion == RELLIS_DISTORTION and m.ignore_ids == [0, 7]
    pts = m.load_lidar(f)
    assert pts.shape == (131072 - 53364, 4) and not (pts[:, :3] == 0).all(1).any()
    pix, lab, x = _project(m, f)
    agree = float((pix == lab).mean())
    assert len(pix) > 7000 and 0.70 < agree < 0.85, (len(pix), agree)  # PROVENANCE: 77.3 % without distortion
    assert (x > 0).all()  # vehicle frame: everything the camera sees is ahead (x forward)
    assert set(np.unique(m.load_mask(f)).tolist()) == {3, 4, 7, 8, 9, 17, 18, 19, 31, 33}
    # without the inversion of transforms.yaml almost nothing agrees
    bad = m.model_copy(deep=True)
    cfl = np.asarray(m.calibration.camera_from_vehicle) @ np.linalg.inv(LIDAR_FROM_VEHICLE)
    bad.calibration.camera_from_vehicle = (np.linalg.inv(cfl) @ LIDAR_FROM_VEHICLE).tolist()
    bad._path = m.path
    pix2, lab2, _ = _project(bad, f)
    assert len(pix2) == 0 or float((pix2 == lab2).mean()) < 0.05
    m2 = import_rellis3d(root, tmp_path / "rl2.yaml", keep_no_return=True, distortion="none")
    assert m2.load_lidar(m2.frames[0]).shape == (131072, 4) and m2.calibration.distortion is None


def _fake_sequence(root: Path, tr: np.ndarray | None = None, mask_id: int = 3, n_labels: int = 10) -> np.ndarray:
    seq = root / "00003"
    rng = np.random.default_rng(0)
    for i in range(2):
        stem = f"frame{i:06d}-15816246{i}0_05{i}"
        write_png(seq / "pylon_camera_node" / f"{stem}.png", rng.integers(0, 255, (12, 16, 3), dtype=np.uint8))
        (seq / "pylon_camera_node" / f"{stem}.png").rename(seq / "pylon_camera_node" / f"{stem}.jpg")
        write_png(seq / "pylon_camera_node_label_id" / f"{stem}.png", np.full((12, 16), mask_id, np.uint8))
        (seq / "os1_cloud_node_kitti_bin").mkdir(parents=True, exist_ok=True)
        pts = rng.standard_normal((10, 4)).astype(np.float32)
        pts[0] = 0  # a no-return point
        pts.tofile(seq / "os1_cloud_node_kitti_bin" / f"{i:06d}.bin")
        (seq / "os1_cloud_node_semantickitti_label_id").mkdir(parents=True, exist_ok=True)
        (np.arange(n_labels, dtype=np.uint32) | (7 << 16)).tofile(seq / "os1_cloud_node_semantickitti_label_id" / f"{i:06d}.label")
    (root / "calibration" / "00003").mkdir(parents=True)
    (root / "calibration" / "00003" / "camera_info.txt").write_text("20 21 8 6\n")
    (root / "calibration" / "00003" / "transforms.yaml").write_text(TF)
    P = np.tile(np.eye(4), (2, 1, 1))
    P[1, :3, 3] = [1.0, 2.0, 0.5]
    c, s = np.cos(0.3), np.sin(0.3)
    P[1, :2, :2] = [[c, -s], [s, c]]
    np.savetxt(seq / "poses.txt", P[:, :3, :].reshape(2, 12))
    if tr is not None:
        (seq / "calib.txt").write_text("P0: " + " ".join(["0"] * 12) + "\nTr: " + " ".join(map(str, tr[:3].ravel())) + "\n")
    return P


def test_sequence_layout_with_poses_and_calib_tr(tmp_path: Path):
    P = _fake_sequence(tmp_path / "R")
    m = import_rellis3d(tmp_path / "R", tmp_path / "o.yaml")
    assert [f.id for f in m.frames] == ["00003_000000", "00003_000001"]
    assert m.frames[1].image == "o/images/00003/frame000001-1581624610_051.jpg"
    np.testing.assert_allclose(m.pose(m.frames[1]), P[1] @ LIDAR_FROM_VEHICLE, atol=1e-9)
    assert m.calibration.K == [[20, 0, 8], [0, 21, 6], [0, 0, 1]]
    f = m.frames[0]
    assert m.load_lidar(f).shape == (9, 4)
    np.testing.assert_array_equal(m.load_lidar_labels(f), np.arange(1, 10))  # instance bits dropped, row 0 gone
    tr = np.eye(4)
    tr[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    tr[:3, 3] = [0.1, 0.2, 0.3]
    P = _fake_sequence(tmp_path / "R2", tr=tr)
    m = import_rellis3d(tmp_path / "R2", tmp_path / "o2.yaml")
    np.testing.assert_allclose(m.pose(m.frames[1]), np.linalg.inv(tr) @ P[1] @ tr @ LIDAR_FROM_VEHICLE, atol=1e-9)


def test_errors_name_the_file_and_write_nothing(tmp_path: Path):
    _fake_sequence(tmp_path / "A", mask_id=2)  # 2 is not a RELLIS id
    with pytest.raises(OffroadError, match=r"frame000000.*\.png: mask ids \[2\] are not in the RELLIS-3D ontology"):
        import_rellis3d(tmp_path / "A", tmp_path / "o.yaml")
    _fake_sequence(tmp_path / "B", n_labels=9)
    with pytest.raises(OffroadError, match=r"000000\.label: 9 labels for 10 points"):
        import_rellis3d(tmp_path / "B", tmp_path / "o.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A", "B"]
    with pytest.raises(OffroadError, match="no RELLIS-3D images"):
        import_rellis3d(tmp_path / "nothing", tmp_path / "o.yaml")


def test_ontology_table():
    classes, ignore = load_ontology()
    assert len(classes) == 20 and ignore == [0, 7]
    assert {c.id: c.name for c in classes}[34] == "rubble"
