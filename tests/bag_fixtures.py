"""Write small ROS bags with rosbags' own writers from a synthetic manifest (images, scans, poses, tf)."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

T0 = 1_700_000_000 * 10**9   # first frame's stamp (ns)
DT = 100_000_000             # 10 Hz camera


def _msgs(ros: int):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # Noetic's store lacks tf2_msgs: register it
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    ser = (lambda m, t: ts.serialize_ros1(m, t)) if ros == 1 else (lambda m, t: ts.serialize_cdr(m, t))

    def header(ns, frame):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame) if ros == 1 else \
            T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    return ts, T, ser, header


def _pose_msgs(T, m4):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(m4[:3, :3]).as_quat()
    return (T["geometry_msgs/msg/Point"](x=m4[0, 3], y=m4[1, 3], z=m4[2, 3]),
            T["geometry_msgs/msg/Vector3"](x=m4[0, 3], y=m4[1, 3], z=m4[2, 3]),
            T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))


def write_bag(manifest_path: Path, bag: Path, ros: int = 1, storage: str = "sqlite3", compressed: bool = False,
              odom_every: int = 2, with_tf_pose: bool = False, only: tuple = (), encoding: str = "rgb8") -> Path:
    """A bag of the manifest's frames: ``/camera/image`` (rgb8, or PNG CompressedImage), ``/camera/info``,
    ``/lidar/points`` (x y z intensity float32), ``/odom`` (every ``odom_every``-th frame: the others are
    interpolated on import), ``/tf_static`` (base_link -> camera_optical, base_link -> velodyne) and, with
    ``with_tf_pose``, ``/tf`` world -> base_link at every frame. ``only``: write only these topics.
    ``encoding``: ``rgb8``, ``bayer_<pattern>8`` (the frames sampled into that mosaic by :func:`mosaic`), or
    ``mono16`` (the frames' grey as 12-bit data, :func:`twelve_bit`)."""
    from offroadlib.data.transforms import invert_transform
    from offroadlib.data.manifest import load_manifest

    m = load_manifest(manifest_path)
    ts, T, ser, header = _msgs(ros)
    c = m.calibration
    if ros == 1:
        from rosbags.rosbag1 import Writer

        w = Writer(bag)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    img_t = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    topics = {"/camera/image": img_t, "/camera/info": "sensor_msgs/msg/CameraInfo",
              "/lidar/points": "sensor_msgs/msg/PointCloud2", "/odom": "nav_msgs/msg/Odometry",
              "/tf_static": "tf2_msgs/msg/TFMessage", "/tf": "tf2_msgs/msg/TFMessage"}
    if not with_tf_pose:
        topics.pop("/tf")
    if only:
        topics = {k: v for k, v in topics.items() if k in only}
    with w:
        conns = {k: w.add_connection(k, v, typestore=ts) for k, v in topics.items()}

        def put(topic, msg, ns):
            if topic in conns:
                w.write(conns[topic], ns, ser(msg, topics[topic]))

        def tf_msg(ns, parent, child, m4):
            _, v, q = _pose_msgs(T, m4)
            return T["geometry_msgs/msg/TransformStamped"](header=header(ns, parent), child_frame_id=child,
                                                           transform=T["geometry_msgs/msg/Transform"](translation=v, rotation=q))

        static = [tf_msg(T0, "base_link", "camera_optical", invert_transform(np.asarray(c.camera_from_vehicle))),
                  tf_msg(T0, "base_link", "velodyne", invert_transform(np.asarray(c.lidar_from_vehicle)))]
        put("/tf_static", T["tf2_msgs/msg/TFMessage"](transforms=static), T0)
        k = np.asarray(c.K, float).ravel()
        zeros = np.zeros(5)
        info_kw = dict(header=header(T0, "camera_optical"), height=c.height, width=c.width, distortion_model="plumb_bob",
                       binning_x=0, binning_y=0, roi=T["sensor_msgs/msg/RegionOfInterest"](
                           x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
        arrays = dict(D=zeros, K=k, R=np.eye(3).ravel(), P=np.zeros(12)) if ros == 1 else \
            dict(d=zeros, k=k, r=np.eye(3).ravel(), p=np.zeros(12))
        put("/camera/info", T["sensor_msgs/msg/CameraInfo"](**info_kw, **arrays), T0)
        fields = [T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
                  for i, n in enumerate(("x", "y", "z", "intensity"))]
        for i, f in enumerate(m.frames):  # one frame's messages at a time
            ns = T0 + i * DT
            img = m.load_image(f)
            if compressed:
                from PIL import Image

                buf = io.BytesIO()
                Image.fromarray(img).save(buf, format="PNG")
                msg = T["sensor_msgs/msg/CompressedImage"](header=header(ns, "camera_optical"), format="png",
                                                           data=np.frombuffer(buf.getvalue(), np.uint8))
            else:
                if encoding == "mono16":  # 12-bit data in 16-bit samples: the frame's grey g as (g << 4) | (g >> 4)
                    raw = np.ascontiguousarray(twelve_bit(img).astype("<u2")).view(np.uint8)
                else:
                    raw = img if encoding == "rgb8" else mosaic(img, encoding[len("bayer_"):len("bayer_") + 4])
                msg = T["sensor_msgs/msg/Image"](header=header(ns, "camera_optical"), height=img.shape[0],
                                                 width=img.shape[1], encoding=encoding, is_bigendian=0,
                                                 step=raw.shape[1] * (3 if raw.ndim == 3 else 1),
                                                 data=np.ascontiguousarray(raw).reshape(-1))
            put("/camera/image", msg, ns)
            if f.lidar:
                pts = m.load_lidar(f).astype(np.float32)
                put("/lidar/points", T["sensor_msgs/msg/PointCloud2"](
                    header=header(ns + 20_000_000, "velodyne"), height=1, width=len(pts), fields=fields,
                    is_bigendian=False, point_step=16, row_step=16 * len(pts), data=pts.view(np.uint8).reshape(-1),
                    is_dense=True), ns + 20_000_000)
            pose = m.pose(f)
            if i % odom_every == 0 or i == len(m.frames) - 1:
                p, _, q = _pose_msgs(T, pose)
                cov = np.zeros(36)
                put("/odom", T["nav_msgs/msg/Odometry"](
                    header=header(ns, "world"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](position=p, orientation=q),
                                                                   covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0, y=0, z=0)), covariance=cov)), ns)
            if with_tf_pose:
                put("/tf", T["tf2_msgs/msg/TFMessage"](transforms=[tf_msg(ns, "world", "base_link", pose)]), ns)
    return bag


def twelve_bit(img: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint16 12-bit samples of an RGB frame's grey ``g`` (the channel mean, uint8): ``(g << 4) | (g >> 4)``,
    so that their top 8 of 12 bits are ``g`` again."""
    g = img.astype(np.uint16).mean(-1).astype(np.uint16)
    return (g << 4) | (g >> 4)


def mosaic(img: np.ndarray, pattern: str) -> np.ndarray:
    """``(H, W, 3)`` -> the ``(H, W)`` Bayer mosaic a sensor of ``pattern`` (``rggb``, ``bggr``, ``gbrg``,
    ``grbg``: the top-left 2x2 cell, row by row) records, by hand (an independent reference for the decoder)."""
    ch = {"r": 0, "g": 1, "b": 2}
    out = np.empty(img.shape[:2], img.dtype)
    for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        out[dy::2, dx::2] = img[dy::2, dx::2, ch[pattern[k]]]
    return out
