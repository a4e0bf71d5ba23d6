"""ROS message decoding (images of every supported encoding, clouds of any layout, poses, CameraInfo)."""
from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from offroadlib.data.adapters import ros_msgs as rm


def test_images_of_each_encoding_with_row_padding():
    rgb = np.random.default_rng(0).integers(0, 255, (3, 4, 3), dtype=np.uint8)
    padded = np.pad(rgb.reshape(3, 12), ((0, 0), (0, 4))).ravel()   # rows of 12 bytes in a 16-byte step
    assert np.array_equal(rm.decode_image(NS(encoding="rgb8", height=3, width=4, step=16, data=padded)), rgb)
    bgra = np.concatenate([rgb[..., ::-1], np.full((3, 4, 1), 7, np.uint8)], -1)
    assert np.array_equal(rm.decode_image(NS(encoding="bgra8", height=3, width=4, step=16, data=bgra.ravel())), rgb)
    mono = rgb[..., 0]
    out = rm.decode_image(NS(encoding="mono8", height=3, width=4, step=4, data=mono.ravel()))
    assert out.shape == (3, 4, 3) and np.array_equal(out[..., 2], mono)
    m16 = (mono.astype(np.uint16) << 8) | 5
    for big in (0, 1):
        data = m16.astype(">u2" if big else "<u2").view(np.uint8).ravel()
        out = rm.decode_image(NS(encoding="mono16", height=3, width=4, step=8, data=data, is_bigendian=big))
        assert np.array_equal(out[..., 0], mono)
    with pytest.raises(ValueError, match="needs 48 bytes"):
        rm.decode_image(NS(encoding="rgb8", height=3, width=4, step=16, data=np.zeros(10, np.uint8)))


def _cloud(pts, big=False, extra=True):
    names = ["x", "y", "z", "ring", "intensity"] if extra else ["x", "y", "z"]
    fmt = {"x": "f4", "y": "f4", "z": "f4", "ring": "u2", "intensity": "f4"}
    dt = np.dtype({"names": names, "formats": [(">" if big else "<") + fmt[n] for n in names],
                   "offsets": [0, 4, 8, 12, 16][:len(names)], "itemsize": 24 if extra else 12})
    rec = np.zeros(len(pts), dt)
    for i, n in enumerate(("x", "y", "z")):
        rec[n] = pts[:, i]
    if extra:
        rec["intensity"], rec["ring"] = pts[:, 3], 3
    fields = [NS(name=n, offset=dt.fields[n][1], datatype={"f4": 7, "u2": 4}[fmt[n]], count=1) for n in names]
    return NS(fields=fields, height=1, width=len(pts), point_step=dt.itemsize, is_bigendian=big,
              data=np.frombuffer(rec.tobytes(), np.uint8))


def test_clouds_any_layout_nan_dropped():
    pts = np.array([[1, 2, 3, 0.5], [np.nan, 0, 0, 1], [4, 5, 6, 0.25]], np.float32)
    for big in (False, True):
        out = rm.decode_cloud(_cloud(pts, big))
        np.testing.assert_array_equal(out, pts[[0, 2]])
    out = rm.decode_cloud(_cloud(pts, extra=False))
    np.testing.assert_array_equal(out[:, :3], pts[[0, 2], :3])
    assert (out[:, 3] == 0).all()
    bad = _cloud(pts)
    bad.fields = bad.fields[1:]
    with pytest.raises(ValueError, match="no 'x' field"):
        rm.decode_cloud(bad)


def test_poses_and_camera_info():
    q = NS(w=0.0, x=0.0, y=0.0, z=2.0)   # not unit: normalised
    ps = NS(pose=NS(position=NS(x=1, y=2, z=3), orientation=q))
    p, qq = rm.pose_of(ps)
    assert p.tolist() == [1, 2, 3] and qq.tolist() == [0, 0, 0, 1]
    odom = NS(pose=NS(pose=NS(position=NS(x=1, y=2, z=3), orientation=q)))
    assert rm.pose_of(odom)[0].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="not a rotation"):
        rm.pose_of(NS(pose=NS(position=NS(x=0, y=0, z=0), orientation=NS(w=0, x=0, y=0, z=0))))
    k = np.array([100.0, 0, 50, 0, 100, 40, 0, 0, 1])
    for kw in ({"K": k, "D": np.zeros(5)}, {"k": k, "d": np.array([0.1, 0, 0, 0, 0])}):
        info = rm.camera_info(NS(width=100, height=80, distortion_model="plumb_bob", **kw))
        assert info["size"] == (100, 80) and info["K"][0][2] == 50
    assert info["distortion"] == [0.1, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="fx, fy > 0"):
        rm.camera_info(NS(width=1, height=1, k=np.zeros(9), d=[]))
