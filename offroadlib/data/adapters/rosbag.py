"""ROS bag adapter: ROS 1 ``.bag`` and ROS 2 bags (sqlite3 ``.db3`` or ``.mcap``) -> a manifest, with the
pure-Python ``rosbags`` library (no ROS install).

``import_rosbag(bag, out, image_topic, cloud_topic=None, odom_topic=None | tf_frame=None,
camera_info_topic=None, rate=None, bit_depth=16)``:

- frames: the image topic's messages (``sensor_msgs/Image`` raw, or ``CompressedImage`` whose
  bytes are kept as they are; 16-bit raw images hold ``bit_depth``-bit data, scaled to 8 bits by their top 8
  bits, and a note says when they look like fewer bits than that), at most ``rate`` per second of message time (``header.stamp``,
  the bag's receive time when the header has none); each frame records ``timestamp`` (s) and
  ``source`` (``bag:topic@stamp_ns``);
- LiDAR: the ``PointCloud2`` nearest in time (within ``max_lidar_dt`` s) -> ``lidar/F.bin``
  (float32 x y z intensity, in the cloud's own frame);
- poses: ``world_from_vehicle`` interpolated (linear position, spherical-linear rotation) at the
  frame's time from the odometry topic, or from tf (``/tf``, ``/tf_static``) as the pose of
  ``tf_frame`` in the root of its tree; frames outside the pose time range get none (counted);
- calibration: image size, ``K`` and distortion (plumb-bob, rational, fisheye) from CameraInfo; ``camera_from_vehicle``
  and ``lidar_from_vehicle`` from tf between the vehicle frame (``tf_frame`` or the odometry's
  ``child_frame_id``) and the image's / cloud's ``header.frame_id`` (a ROS optical frame is the
  OpenCV camera frame of ``docs/CONVENTIONS.md``).

Everything goes to a staging folder and appears at once (nothing half-written). A bag that cannot
be read (truncated, not a bag), a topic that is not there or has the wrong type, a message that
does not decode, are one error naming the bag, the topic and the message.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, Optional

import numpy as np

from ...errors import fail
from . import raw_images, ros_msgs as rm
from ._common import output_layout, staged_output, write_manifest
from .rosbag_tf import TfTree, interpolate_poses

__all__ = ["import_rosbag", "open_bag"]


def open_bag(bag: Path):
    """An opened ``rosbags.highlevel.AnyReader`` (ROS 2 bags without type definitions: Humble's types)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not bag.exists():
        raise fail("bag not found", bag, None, "--bag")
    try:
        r = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        r.open()
        return r
    except Exception as exc:  # rosbags raises its own reader errors (truncated, not indexed, not a bag)
        raise fail(f"cannot read the bag ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})",
                   bag, None, "--bag") from None


def _conn(reader, bag: Path, topic: str, types: tuple[str, ...], flag: str):
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        have = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
        raise fail(f"no topic '{topic}' in the bag (topics: {have})", bag, None, flag)
    bad = [c.msgtype for c in conns if c.msgtype not in types]
    if bad:
        raise fail(f"topic '{topic}' carries {bad[0]}, expected {' or '.join(types)}", bag, None, flag)
    return conns


def _messages(reader, conns, bag: Path, topic: str) -> Iterator[tuple[int, int, Any]]:
    """``(index, bag time ns, message)`` of ``conns``; read or decode errors become one OffroadError."""
    it = reader.messages(connections=conns)
    i = 0
    while True:
        try:
            conn, t, raw = next(it)
        except StopIteration:
            return
        except Exception as exc:  # a truncated chunk, a corrupt record
            raise fail(f"the bag breaks off after {i} messages ({type(exc).__name__}: {exc})"[:300], bag,
                       f"topic '{topic}'", f"message {i}") from None
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise fail(f"message does not decode as {conn.msgtype} ({type(exc).__name__})", bag, f"topic '{topic}'",
                       f"message {i}") from None
        yield i, int(t), msg
        i += 1


def _nearest(t: np.ndarray, at: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Index into ``t (C,)`` of the sample nearest each time ``at (F,)`` (any order) and whether it lies within ``tol``.

    >>> _nearest(np.array([0, 10, 30]), np.array([4, 6, 29, 100]), 5)
    (array([0, 1, 2, 2]), array([ True,  True,  True, False]))
    """
    if not len(t):
        return np.zeros(len(at), np.int64), np.zeros(len(at), bool)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    j = np.clip(np.searchsorted(ts, at), 1, max(1, len(ts) - 1)) if len(ts) > 1 else np.zeros(len(at), np.int64)
    if len(ts) > 1:
        j = np.where(np.abs(ts[j - 1] - at) <= np.abs(ts[j] - at), j - 1, j)
    idx = order[j]
    return idx, np.abs(t[idx] - at) <= tol


def _time(msg: Any, bag_ns: int) -> int:
    return rm.stamp_ns(msg) or bag_ns


def import_rosbag(bag: str | Path, out: str | Path, image_topic: str, cloud_topic: Optional[str] = None,
                  odom_topic: Optional[str] = None, tf_frame: Optional[str] = None,
                  camera_info_topic: Optional[str] = None, rate: Optional[float] = None,
                  max_lidar_dt: float = 0.1, max_pose_gap: float = 0.5, dataset: str = "rosbag", bit_depth: int = 16):
    """Convert a bag into a manifest (see the module docstring). Returns ``(manifest, notes)``.

    Raises:
        OffroadError: unreadable bag, missing or mistyped topic, undecodable message, images of
            several sizes, no image, bad arguments.
    """
    from ...io import write_png
    from ..manifest import Manifest
    from ..records import Calibration, Frame, Pose

    bag = Path(bag)
    if odom_topic and tf_frame:
        raise fail("give --odom-topic or --tf, not both", None, None, "--odom-topic/--tf")
    if rate is not None and not rate > 0:
        raise fail(f"--rate must be > 0 frames per second, got {rate}", None, None, "--rate")
    bit_depth = raw_images.check_bit_depth(bit_depth)
    top16 = -1  # the largest 16-bit sample seen (for the note on data of fewer bits)
    reader = open_bag(bag)
    notes: list[str] = []
    try:
        img_c = _conn(reader, bag, image_topic, rm.IMAGE_TYPES, "--image-topic")
        cloud_c = _conn(reader, bag, cloud_topic, rm.CLOUD_TYPES, "--cloud-topic") if cloud_topic else None
        odom_c = _conn(reader, bag, odom_topic, rm.ODOM_TYPES, "--odom-topic") if odom_topic else None
        info_c = _conn(reader, bag, camera_info_topic, rm.INFO_TYPES, "--camera-info-topic") if camera_info_topic else None
        tf_c = [c for c in reader.connections if c.topic in ("/tf", "/tf_static") and c.msgtype in rm.TF_TYPES]
        if tf_frame and not tf_c:
            raise fail("--tf needs /tf or /tf_static messages and the bag has none", bag, None, "--tf")
        tree = TfTree()
        for c in tf_c:  # the transform tree (small): static and dynamic edges
            for i, t, msg in _messages(reader, [c], bag, c.topic):
                for tr in msg.transforms:
                    try:
                        tree.add(*rm.transform_of(tr), stamp=_time(tr, t), static=c.topic == "/tf_static")
                    except ValueError as exc:
                        raise fail(str(exc), bag, f"topic '{c.topic}'", f"message {i}") from None
        vehicle = tf_frame
        pose_t, pose_p, pose_q = [], [], []
        if odom_c:
            for i, t, msg in _messages(reader, odom_c, bag, odom_topic):
                try:
                    p, q = rm.pose_of(msg)
                except ValueError as exc:
                    raise fail(str(exc), bag, f"topic '{odom_topic}'", f"message {i}") from None
                pose_t.append(_time(msg, t))
                pose_p.append(p)
                pose_q.append(q)
                vehicle = vehicle or (str(getattr(msg, "child_frame_id", "")).lstrip("/") or None)
            if not pose_t:
                raise fail("the odometry topic has no messages", bag, f"topic '{odom_topic}'", "--odom-topic")
        info = None
        if info_c:
            for i, t, msg in _messages(reader, info_c, bag, camera_info_topic):
                try:
                    info = rm.camera_info(msg)
                except ValueError as exc:
                    raise fail(str(exc), bag, f"topic '{camera_info_topic}'", f"message {i}") from None
                break
            if info is None:
                raise fail("the CameraInfo topic has no messages", bag, f"topic '{camera_info_topic}'", "--camera-info-topic")
        cloud_t, cloud_frame = [], None
        if cloud_c:
            for i, t, msg in _messages(reader, cloud_c, bag, cloud_topic):  # stamps only: clouds are read later
                cloud_t.append(_time(msg, t))
                cloud_frame = cloud_frame or str(msg.header.frame_id).lstrip("/")
        lay = output_layout(out)
        frames: list = []
        size = None
        cam_frame = None
        last = None
        period = 1e9 / rate if rate else 0.0
        with staged_output(lay) as stage:
            for i, t, msg in _messages(reader, img_c, bag, image_topic):  # one image in memory at a time
                ts = _time(msg, t)
                if last is not None and ts - last < period * 0.999:
                    continue
                try:
                    img = rm.decode_image(msg, bit_depth)
                    top16 = max(top16, rm.max_sample16(msg))
                except ValueError as exc:
                    raise fail(str(exc), bag, f"topic '{image_topic}'", f"message {i}") from None
                hw = (img.shape[1], img.shape[0])
                if size is not None and hw != size:
                    raise fail(f"image is {hw[0]}x{hw[1]}, earlier images {size[0]}x{size[1]} (one size per manifest)",
                               bag, f"topic '{image_topic}'", f"message {i}")
                size, last = hw, ts
                cam_frame = cam_frame or str(msg.header.frame_id).lstrip("/") or None
                fid = f"{len(frames):06d}"
                if hasattr(msg, "format") and not hasattr(msg, "encoding"):  # keep compressed bytes as they are
                    suf = ".png" if "png" in str(msg.format).lower() else ".jpg"
                    (stage / "images").mkdir(parents=True, exist_ok=True)
                    (stage / "images" / f"{fid}{suf}").write_bytes(bytes(np.asarray(msg.data, np.uint8)))
                else:
                    suf = ".png"
                    write_png(stage / "images" / f"{fid}.png", img)
                frames.append(Frame(id=fid, image=lay.rel(lay.data / "images" / f"{fid}{suf}"), timestamp=ts / 1e9,
                                    sequence=bag.stem, source=f"{bag.name}:{image_topic}@{ts}"))
            if not frames:
                raise fail("the image topic has no messages", bag, f"topic '{image_topic}'", "--image-topic")
            notes += raw_images.low_bits_note(top16, bit_depth)
            times = np.array([round(f.timestamp * 1e9) for f in frames], np.int64)
            if cloud_c:
                ct = np.asarray(cloud_t, np.int64)
                nearest, ok = _nearest(ct, times, max_lidar_dt * 1e9)
                want = {int(j): [k for k in np.flatnonzero(ok & (nearest == j))] for j in np.unique(nearest[ok])}
                (stage / "lidar").mkdir(parents=True, exist_ok=True)
                for i, t, msg in _messages(reader, cloud_c, bag, cloud_topic):
                    if i not in want:
                        continue
                    try:
                        pts = rm.decode_cloud(msg)
                    except ValueError as exc:
                        raise fail(str(exc), bag, f"topic '{cloud_topic}'", f"message {i}") from None
                    for k in want[i]:
                        pts.astype(np.float32).tofile(stage / "lidar" / f"{frames[k].id}.bin")
                        frames[k].lidar = lay.rel(lay.data / "lidar" / f"{frames[k].id}.bin")
                if (~ok).any():
                    notes.append(f"{int((~ok).sum())} frames have no scan within {max_lidar_dt} s (no LiDAR)")
            poses = None
            if odom_c:
                poses = interpolate_poses(np.asarray(pose_t), np.asarray(pose_p), np.asarray(pose_q), times,
                                          max_gap=max_pose_gap * 1e9)
            elif tf_frame:
                poses = [tree.pose(tf_frame, int(t)) for t in times]
                if all(p is None for p in poses):
                    raise fail(f"tf has no transform chain to '{tf_frame}' at the image times "
                               f"(frames in tf: {', '.join(tree.frames()) or 'none'})", bag, None, "--tf")
            if poses is not None:
                for f, p in zip(frames, poses):
                    if p is not None:
                        f.pose = Pose(matrix=np.asarray(p).tolist())
                missing = sum(p is None for p in poses)
                if missing:
                    notes.append(f"{missing} frames lie outside the pose time range (no pose)")
            calib: dict[str, Any] = {"image_size": size}
            if info is not None:
                if tuple(info["size"]) != tuple(size):
                    notes.append(f"CameraInfo says {info['size'][0]}x{info['size'][1]}, images are "
                                 f"{size[0]}x{size[1]}: K not used")
                else:
                    calib["K"], calib["distortion"] = info["K"], info["distortion"]
                    calib["distortion_model"] = info["distortion_model"]
            t0 = int(times[0])
            for name, sensor in (("camera_from_vehicle", cam_frame), ("lidar_from_vehicle", cloud_frame)):
                if not (vehicle and sensor):
                    continue
                tr = tree.relative(sensor, vehicle, t0)  # sensor_from_vehicle
                if tr is not None:
                    calib[name] = tr.tolist()
                else:
                    notes.append(f"tf does not connect '{vehicle}' and '{sensor}': no {name}")
            if "camera_from_vehicle" not in calib or "K" not in calib:
                notes.append("no camera K and camera_from_vehicle: frames can be segmented, not mapped")
            m = Manifest(dataset=dataset, calibration=Calibration(**{k: v for k, v in calib.items() if v is not None}),
                         frames=frames)
        return write_manifest(m, lay), notes
    finally:
        reader.close()
