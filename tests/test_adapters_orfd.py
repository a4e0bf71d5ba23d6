"""ORFD adapter: depth + calibration give the ground plane; layouts, splits, errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.orfd import L_FROM_VEHICLE, import_orfd, read_orfd_calib
from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import load_manifest

from conftest import shared_data

RT = np.array([[1, 0, 0, 0.1], [0, 0, -1, 0.2], [0, 1, 0, 0.3], [0, 0, 0, 1.0]])  # L (x right, y fwd, z up) -> camera


def _calib_text(fx: float = 20.0) -> str:
    return (f"cam_K: {fx} 0 8 0 {fx} 6 0 0 1\ncam_RT: " + " ".join(map(str, RT.ravel()))
            + "\nlidar_R: 1 0 0 0 1 0 0 0 1\nlidar_T: 0 0 0\n")


def _fake(root: Path, seqs: dict[str, str], fx_second: float = 20.0) -> None:
    rng = np.random.default_rng(0)
    for k, (seq, sub) in enumerate(seqs.items()):
        d = root / sub / seq if sub else root / seq
        for ts in ("1623721491895", "1623721491991"):
            write_png(d / "image_data" / f"{ts}.png", rng.integers(0, 255, (12, 16, 3), dtype=np.uint8))
            write_png(d / "dense_depth" / f"{ts}.png", np.full((12, 16), 512 * (k + 1), np.uint16))
            (d / "calib").mkdir(parents=True, exist_ok=True)
            (d / "calib" / f"{ts}.txt").write_text(_calib_text(20.0 if k == 0 else fx_second))


def test_tiny_orfd_split_folders_depth_and_frames(tmp_path: Path):
    _fake(tmp_path / "ORFD", {"s1": "training", "s2": "testing"})
    m = import_orfd(tmp_path / "ORFD", tmp_path / "o.yaml")
    assert [(f.id, f.split) for f in m.frames] == [("s1_1623721491895", "train"), ("s1_1623721491991", "train"),
                                                  ("s2_1623721491895", "test"), ("s2_1623721491991", "test")]
    f = m.frames[2]
    assert f.timestamp == pytest.approx(1623721491.895) and f.depth.scale == 256.0
    assert f.image == "o/images/s2/1623721491895.png"
    np.testing.assert_allclose(m.load_depth(f), 4.0)  # 1024 / 256
    c = m.calibration.transform("camera_from_vehicle")
    # vehicle x forward -> camera z forward; vehicle y left -> camera -x; vehicle z up -> camera -y
    np.testing.assert_allclose(c[:3, :3] @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(c[:3, :3] @ [0, 1, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(c[:3, :3] @ [0, 0, 1], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(m.calibration.transform("lidar_from_vehicle"), L_FROM_VEHICLE, atol=1e-12)


def test_errors(tmp_path: Path):
    _fake(tmp_path / "A", {"s1": "", "s2": ""}, fx_second=30.0)
    with pytest.raises(OffroadError, match=r"s2/calib/1623721491895.txt: calibration differs"):
        import_orfd(tmp_path / "A", tmp_path / "o.yaml")
    _fake(tmp_path / "B", {"s1": ""})
    (tmp_path / "B" / "s1" / "dense_depth" / "1623721491991.png").unlink()
    with pytest.raises(OffroadError, match=r"1623721491991.png: dense depth file missing"):
        import_orfd(tmp_path / "B", tmp_path / "o.yaml")
    (tmp_path / "bad.txt").write_text("cam_K: 1 2 3\n")
    with pytest.raises(OffroadError, match=r"bad.txt: field 'cam_K': needs 9 values"):
        read_orfd_calib(tmp_path / "bad.txt")
    assert not (tmp_path / "o.yaml").exists() and not (tmp_path / "o").exists()


def test_shared_orfd_depth_lands_on_the_ground_plane(tmp_path: Path):
    root = shared_data("orfd_examples")
    out = tmp_path / "o.yaml"
    assert main(["import", "orfd", "--root", str(root), "--out", str(out)]) == 0
    assert main(["validate", str(out)]) == 0
    m = load_manifest(out)
    assert len(m.frames) == 6 and {f.sequence for f in m.frames} == {"y0613_1242"}
    f = m.frames[0]
    d = m.load_depth(f)[380:]
    v, u = np.mgrid[380:720, 0:1280]
    ok = d > 0
    ray = np.linalg.inv(m.calibration.K_array()) @ np.stack([u[ok], v[ok], np.ones(ok.sum())])
    pc = np.vstack([ray * d[ok], np.ones(ok.sum())])
    pv = np.linalg.inv(m.calibration.transform("camera_from_vehicle")) @ pc
    assert np.median(pv[2]) == pytest.approx(-1.70, abs=0.05)  # PROVENANCE: z = -1.70 m, std 0.04
    assert np.percentile(np.abs(pv[2] - np.median(pv[2])), 75) < 0.08
    assert np.percentile(pv[0], 5) > 3.0  # ahead of the vehicle (x forward)
