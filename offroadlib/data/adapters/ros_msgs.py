"""Decoding of deserialised ROS messages (``rosbags`` objects) into arrays: images, point clouds,
poses, camera calibration and tf transforms. Pure functions, no ROS install; ROS 1 and ROS 2 field
spellings both accepted (``K`` / ``k``). Errors are ``ValueError`` s the bag importer turns into one
line naming the bag, the topic and the message.

Examples:
    >>> from types import SimpleNamespace as NS
    >>> import numpy as np
    >>> img = NS(encoding="bgr8", height=1, width=2, step=6, data=np.array([1, 2, 3, 4, 5, 6], np.uint8))
    >>> decode_image(img).tolist()
    [[[3, 2, 1], [6, 5, 4]]]
"""
from __future__ import annotations

import io
from typing import Any

import numpy as np

from . import raw_images

__all__ = ["stamp_ns", "SIXTEEN_BIT", "max_sample16", "decode_image", "decode_cloud", "pose_of", "transform_of", "camera_info",
           "IMAGE_TYPES", "CLOUD_TYPES", "ODOM_TYPES", "INFO_TYPES", "TF_TYPES"]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CLOUD_TYPES = ("sensor_msgs/msg/PointCloud2",)
ODOM_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped")
INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)
TF_TYPES = ("tf2_msgs/msg/TFMessage",)

_CH = {"rgb8": (3, None), "bgr8": (3, [2, 1, 0]), "rgba8": (4, None), "bgra8": (4, [2, 1, 0]), "mono8": (1, None),
       "8UC1": (1, None), "8UC3": (3, None)}
_PF = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}  # sensor_msgs/PointField datatypes


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` in nanoseconds (0 when the message has no header)."""
    h = getattr(msg, "header", None)
    st = getattr(h, "stamp", None)
    if st is None:
        return 0
    return int(getattr(st, "sec", 0)) * 1_000_000_000 + int(getattr(st, "nanosec", getattr(st, "nsec", 0)))


SIXTEEN_BIT = ("mono16", "16UC1", "bayer_rggb16", "bayer_bggr16", "bayer_gbrg16", "bayer_grbg16")


def max_sample16(msg: Any) -> int:
    """The largest sample of a raw 16-bit image message (:data:`SIXTEEN_BIT`), -1 for any other image."""
    if not hasattr(msg, "encoding") or str(msg.encoding) not in SIXTEEN_BIT:
        return -1
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    rows = np.asarray(msg.data, np.uint8)[: h * step].reshape(h, step)
    return int(raw_images.samples16(rows, h, w, bool(getattr(msg, "is_bigendian", 0))).max())


def decode_image(msg: Any, bits: int = 16) -> np.ndarray:
    """``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8, mono16/16UC1 scaled to 8 bit, Bayer and YUV 4:2:2:
    :mod:`.raw_images`) or
    ``CompressedImage`` (any format Pillow reads; turned upright by an EXIF orientation, as
    :func:`offroadlib.io.read_image` reads the stored bytes later) -> ``(H, W, 3)`` uint8 RGB.
    ``bits``: the bit depth of the data in 16-bit images (:data:`SIXTEEN_BIT`; e.g. 12 for a 12-bit sensor);
    another value than 16 for any other image is a ValueError."""
    compressed = hasattr(msg, "format") and not hasattr(msg, "encoding")
    if int(bits) != 16 and (compressed or str(msg.encoding) not in SIXTEEN_BIT):
        what = f"compressed '{msg.format}'" if compressed else f"'{msg.encoding}'"
        raise ValueError(f"a bit depth of {bits} is for raw 16-bit images ({', '.join(SIXTEEN_BIT)}); "
                         f"this image is {what}")
    if compressed:
        from PIL import Image

        from ...orientation import upright

        try:
            with Image.open(io.BytesIO(bytes(np.asarray(msg.data, np.uint8)))) as im:
                return np.asarray(upright(im).convert("RGB"))
        except Exception as exc:  # PIL raises many types on a broken payload
            raise ValueError(f"cannot decode the compressed '{msg.format}' image ({type(exc).__name__})") from None
    enc, h, w, step = str(msg.encoding), int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    if h < 1 or w < 1 or data.size < h * step:
        raise ValueError(f"image of {w}x{h}, step {step} needs {h * step} bytes, has {data.size}")
    rows = data[: h * step].reshape(h, step)
    if enc in ("mono16", "16UC1"):
        v = raw_images.top_byte16(rows, h, w, bool(getattr(msg, "is_bigendian", 0)), bits)
        return np.repeat(v[..., None], 3, axis=2)
    if enc.startswith("bayer_"):
        return raw_images.decode_bayer(rows, enc, h, w, bool(getattr(msg, "is_bigendian", 0)), bits)
    if enc in raw_images.YUV422:
        return raw_images.decode_yuv422(rows, enc, h, w)
    if enc not in _CH:
        raise ValueError(f"image encoding '{enc}' is not supported ({', '.join(_CH)}, mono16, bayer_rggb8 and the "
                         f"other Bayer patterns (8 or 16 bit), yuv422, yuv422_yuy2, or a CompressedImage)")
    ch, order = _CH[enc]
    px = rows[:, : w * ch].reshape(h, w, ch)
    if ch == 1:
        return np.repeat(px, 3, axis=2)
    px = px[..., order] if order else px[..., :3]
    return np.ascontiguousarray(px[..., :3])


def decode_cloud(msg: Any) -> np.ndarray:
    """``sensor_msgs/PointCloud2`` -> ``(N, 4)`` float32 ``x y z intensity`` (0 without intensity),
    non-finite points dropped. Fields are read at their offsets (any point_step, any endianness)."""
    fields = {f.name: f for f in msg.fields}
    for k in ("x", "y", "z"):
        if k not in fields:
            raise ValueError(f"point cloud has no '{k}' field (fields: {sorted(fields)})")
    n, step = int(msg.height) * int(msg.width), int(msg.point_step)
    data = np.asarray(msg.data, np.uint8)
    if step < 1 or data.size < n * step:
        raise ValueError(f"point cloud of {n} points x {step} bytes needs {n * step} bytes, has {data.size}")
    end = ">" if bool(msg.is_bigendian) else "<"
    names = [k for k in ("x", "y", "z", "intensity") if k in fields]
    for k in names:
        if int(fields[k].datatype) not in _PF:
            raise ValueError(f"point field '{k}' has unknown datatype {fields[k].datatype}")
    dt = np.dtype({"names": names, "formats": [end + _PF[int(fields[k].datatype)] for k in names],
                   "offsets": [int(fields[k].offset) for k in names], "itemsize": step})
    rec = np.frombuffer(data[: n * step].tobytes(), dtype=dt, count=n)
    out = np.zeros((n, 4), np.float32)
    for i, k in enumerate(names):
        out[:, i] = rec[k]
    return out[np.isfinite(out[:, :3]).all(1)]


def _quat(o: Any) -> np.ndarray:
    q = np.array([o.w, o.x, o.y, o.z], np.float64)
    nq = np.linalg.norm(q)
    if not np.isfinite(q).all() or nq < 1e-9:
        raise ValueError(f"orientation quaternion {q.tolist()} is not a rotation")
    return q / nq


def pose_of(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """Position ``(3,)`` and unit quaternion ``[w, x, y, z]`` of an Odometry / PoseStamped /
    PoseWithCovarianceStamped message."""
    p = msg.pose
    p = getattr(p, "pose", p)  # Odometry.pose and PoseWithCovariance wrap a Pose
    pos = np.array([p.position.x, p.position.y, p.position.z], np.float64)
    if not np.isfinite(pos).all():
        raise ValueError(f"position {pos.tolist()} is not finite")
    return pos, _quat(p.orientation)


def transform_of(t: Any) -> tuple[str, str, np.ndarray, np.ndarray]:
    """``(parent, child, translation (3,), quaternion [w, x, y, z])`` of a TransformStamped."""
    tr = t.transform
    v = np.array([tr.translation.x, tr.translation.y, tr.translation.z], np.float64)
    if not np.isfinite(v).all():
        raise ValueError(f"translation {v.tolist()} is not finite")
    return str(t.header.frame_id).lstrip("/"), str(t.child_frame_id).lstrip("/"), v, _quat(tr.rotation)


def camera_info(msg: Any) -> dict[str, Any]:
    """``{"size": (W, H), "K": 3x3 list, "distortion": list or None, "distortion_model": str or None}`` of a
    CameraInfo message: ``plumb_bob`` (5 values), ``rational_polynomial`` (8) or ``equidistant`` (the fisheye model,
    4; ``fisheye`` and ``kannala_brandt`` read as it). Other models are refused."""
    k = np.array(getattr(msg, "k", getattr(msg, "K", None)), np.float64).reshape(-1)
    if k.size != 9 or not np.isfinite(k).all() or k[0] <= 0 or k[4] <= 0:
        raise ValueError(f"camera matrix K must hold 9 finite values with fx, fy > 0, got {k.tolist()}")
    d = np.asarray(getattr(msg, "d", getattr(msg, "D", [])), np.float64).reshape(-1)
    model = str(getattr(msg, "distortion_model", "") or "")
    model = "equidistant" if model in ("fisheye", "kannala_brandt") else model
    dist, dmodel = None, None
    if model == "equidistant":
        if d.size < 4 or not np.isfinite(d[:4]).all():
            raise ValueError(f"the equidistant (fisheye) model needs 4 finite coefficients, got {d.tolist()}")
        dist, dmodel = list(d[:4]), "equidistant"
    elif d.size and np.any(d):
        n = 8 if model == "rational_polynomial" and d.size >= 8 and np.any(d[5:8]) else 5
        if model not in ("plumb_bob", "rational_polynomial", "") or d.size < 4:
            raise ValueError(f"distortion model '{model}' with {d.size} coefficients is not plumb_bob, "
                             "rational_polynomial or equidistant (leave out --camera-info-topic to import the frames "
                             "unmapped)")
        dist = (list(d[:n]) + [0.0] * 5)[:n]
    kk = k.reshape(3, 3)
    kk[1, 0] = kk[2, 0] = kk[2, 1] = 0.0
    kk[2, 2] = 1.0
    return {"size": (int(msg.width), int(msg.height)), "K": kk.tolist(), "distortion": dist, "distortion_model": dmodel}
