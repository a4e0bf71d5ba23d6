"""``import rosbag``: round trip of bags written by rosbags' own writers (ROS 1 .bag, ROS 2 db3 and mcap)."""
from __future__ import annotations

import numpy as np
import pytest

from offroadlib.cli import main
from offroadlib.data.manifest import load_manifest

from bag_fixtures import write_bag


def _angle(a, b):
    r = a[:3, :3].T @ b[:3, :3]
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


@pytest.mark.parametrize("ros,storage,compressed", [(1, None, False), (2, "sqlite3", True), (2, "mcap", False)])
def test_round_trip(tiny_drive, tmp_path, capsys, ros, storage, compressed):
    man, _ = tiny_drive
    src = load_manifest(man)
    bag = write_bag(man, tmp_path / ("drive.bag" if ros == 1 else "drive"), ros=ros, storage=storage,
                    compressed=compressed)
    out = tmp_path / "imp" / "m.yaml"
    assert main(["import", "rosbag", "--bag", str(bag), "--image-topic", "/camera/image", "--cloud-topic",
                 "/lidar/points", "--odom-topic", "/odom", "--camera-info-topic", "/camera/info", "--out", str(out)]) == 0
    m = load_manifest(out)
    assert len(m.frames) == len(src.frames) and m.frames[0].source.endswith(":/camera/image@1700000000000000000")
    c, s = m.calibration, src.calibration
    np.testing.assert_allclose(c.K, s.K)
    np.testing.assert_allclose(c.camera_from_vehicle, s.camera_from_vehicle, atol=1e-9)
    np.testing.assert_allclose(c.lidar_from_vehicle, s.lidar_from_vehicle, atol=1e-9)
    for i, (f, g) in enumerate(zip(m.frames, src.frames)):
        np.testing.assert_array_equal(m.load_image(f), src.load_image(g))      # pixels (PNG bytes kept as they are)
        np.testing.assert_array_equal(m.load_lidar(f), src.load_lidar(g))      # points, the nearest scan
        assert f.timestamp == pytest.approx(1.7e9 + 0.1 * i)
        a, b = m.pose(f), src.pose(g)
        if i % 2 == 0 or i == len(m.frames) - 1:   # an odometry sample at this time: exact
            np.testing.assert_allclose(a, b, atol=1e-6)
        else:                                      # interpolated halfway between its neighbours
            assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.15 and _angle(a, b) < 3.0
    assert (out.parent / "m").is_dir()


def test_rate_tf_poses_and_camera_only(tiny_drive, tmp_path, capsys):
    man, _ = tiny_drive
    src = load_manifest(man)
    bag = write_bag(man, tmp_path / "tf.bag", ros=1, with_tf_pose=True)
    out = tmp_path / "a" / "m.yaml"
    assert main(["import", "rosbag", "--bag", str(bag), "--image-topic", "/camera/image", "--tf", "base_link",
                 "--rate", "5", "--out", str(out)]) == 0
    m = load_manifest(out)
    assert len(m.frames) == 3            # 10 Hz images at 5 Hz
    np.testing.assert_allclose(m.pose(m.frames[1]), src.pose(src.frames[2]), atol=1e-6)
    np.testing.assert_allclose(m.calibration.camera_from_vehicle, src.calibration.camera_from_vehicle, atol=1e-9)
    assert m.calibration.K is None and all(f.lidar is None for f in m.frames)
    assert "segmented, not mapped" in capsys.readouterr().out   # no CameraInfo: said
    cam = write_bag(man, tmp_path / "cam.bag", ros=1, only=("/camera/image",))
    out2 = tmp_path / "b" / "m.yaml"
    assert main(["import", "rosbag", "--bag", str(cam), "--image-topic", "/camera/image", "--out", str(out2)]) == 0
    m2 = load_manifest(out2)
    assert all(f.pose is None for f in m2.frames) and m2.calibration.camera_from_vehicle is None
