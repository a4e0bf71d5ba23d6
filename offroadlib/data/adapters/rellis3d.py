"""RELLIS-3D adapter: image, id mask, Ouster scan + point labels, intrinsics, extrinsics, poses.

Layouts read: the repository example (one flat folder: ``frameNNNNNN-<s>_<ms>.jpg`` image, same
stem ``.png`` id mask, ``NNNNNN.bin``/``.label``, ``camera_info.txt``, ``transforms.yaml``) and the
published sequences (``<seq>/pylon_camera_node/*.jpg``, ``pylon_camera_node_label_id/*.png``,
``os1_cloud_node_kitti_bin/NNNNNN.bin``, ``os1_cloud_node_semantickitti_label_id/NNNNNN.label``,
``poses.txt``, ``calib.txt``; calibration files in the sequence folder, the root, or
``calibration/<seq>/``). Image and scan are paired by frame number.

Frames (see docs/CONVENTIONS.md):

- ``transforms.yaml`` key ``os1_cloud_node-pylon_camera_node`` holds ``q`` (w x y z) and ``t``;
  the 4x4 built from them is inverted to give camera_from_lidar (as the dataset's lidar2img
  notebook does; without the inversion almost no projected point matches its pixel's class).
- Vehicle frame = the LiDAR frame turned 180 deg about z. The extrinsic shows that the OS1 frame
  here has x pointing backwards and y to the right (the camera's optical axis is LiDAR -x), so
  this turn gives REP-103 axes (x forward, y left, z up) with the origin at the LiDAR.
  ``lidar_from_vehicle = Rz(180)``, ``camera_from_vehicle = camera_from_lidar @ lidar_from_vehicle``.
- ``poses.txt`` (KITTI: 12 values per line, row-major 3x4, one line per scan) is world_from_lidar;
  if ``calib.txt`` has ``Tr`` (12 values) the poses are taken in that frame, SemanticKITTI style:
  world_from_lidar = Tr^-1 P Tr. Frame pose = world_from_lidar @ lidar_from_vehicle.
- Scans: float32 x y z intensity; the all-zero points (no return; 53,364 of 131,072 in the
  example) are dropped by default (``keep_no_return=True`` keeps them), with their labels.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

import numpy as np

from ...errors import fail
from ...io import read_yaml, write_bytes
from ..manifest import Manifest
from ..records import Calibration, ClassInfo, Frame, Pose
from ._common import (apply_split, check_one_size, image_size, output_layout, place_file, quat_to_matrix,
                      from_source, read_pixels, read_split_file, rigid, staged_output, write_manifest)

__all__ = ["load_ontology", "read_camera_info", "read_lidar_to_camera", "read_kitti_poses", "import_rellis3d",
           "LIDAR_FROM_VEHICLE", "RELLIS_DISTORTION"]

#: plumb-bob k1 k2 p1 p2 k3 of the pylon camera, as published in the RELLIS-3D lidar2img notebook
RELLIS_DISTORTION = [-0.134313, -0.025905, 0.002181, 0.00084, 0.0]
#: vehicle (REP-103) -> OS1 LiDAR frame: a 180 deg turn about z
LIDAR_FROM_VEHICLE = np.diag([-1.0, -1.0, 1.0, 1.0])
TRANSFORM_KEY = "os1_cloud_node-pylon_camera_node"
IMAGE_RE = re.compile(r"^frame(\d+)-(\d+)_(\d+)$")


def load_ontology() -> tuple[list[ClassInfo], list[int]]:
    """The shipped RELLIS-3D class table (20 classes) and its ignored ids (void, sky)."""
    from importlib import resources

    raw = read_yaml(Path(str(resources.files("offroadlib") / "data" / "rellis3d_ontology.yaml")))
    classes = [ClassInfo(**c) for c in raw["classes"]]
    return classes, [c.id for c in classes if c.name in raw.get("ignore", [])]


def read_camera_info(path: Path) -> list[list[float]]:
    """``camera_info.txt`` (one line ``fx fy cx cy``) -> K ``(3, 3)`` as nested lists."""
    try:
        v = [float(x) for x in path.read_text().split()]
    except (OSError, ValueError) as exc:
        raise fail(f"cannot read 'fx fy cx cy' ({exc})", path) from None
    if len(v) != 4:
        raise fail(f"expected 4 numbers 'fx fy cx cy', got {len(v)}", path)
    fx, fy, cx, cy = v
    return [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]


def read_lidar_to_camera(path: Path, key: str = TRANSFORM_KEY) -> np.ndarray:
    """camera_from_lidar ``(4, 4)``: the inverse of the transform stored under ``key``."""
    raw = read_yaml(path)
    try:
        q, t = raw[key]["q"], raw[key]["t"]
        qv = np.array([float(q["w"]), float(q["x"]), float(q["y"]), float(q["z"])])
        if not np.all(np.isfinite(qv)) or abs(float(np.linalg.norm(qv)) - 1.0) > 1e-3:
            raise fail(f"quaternion q [w, x, y, z] = {qv.tolist()} must be finite and unit (norm {np.linalg.norm(qv):.4f})",
                       path, None, f"{key}.q")
        R = quat_to_matrix(*qv)
        T = rigid(R, [float(t["x"]), float(t["y"]), float(t["z"])])
    except (KeyError, TypeError, ValueError) as exc:
        raise fail(f"expected {key}: {{q: {{w, x, y, z}}, t: {{x, y, z}}}} ({type(exc).__name__}: {exc})",
                   path, None, key) from None
    return np.linalg.inv(T)


def read_kitti_poses(path: Path) -> np.ndarray:
    """KITTI pose file (12 values a line, row-major 3x4) -> ``(N, 4, 4)``."""
    try:
        a = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as exc:
        raise fail(f"cannot read KITTI poses ({exc})", path) from None
    if a.shape[1] != 12:
        raise fail(f"expected 12 values per line, got {a.shape[1]}", path)
    out = np.tile(np.eye(4), (a.shape[0], 1, 1))
    out[:, :3, :4] = a.reshape(-1, 3, 4)
    return out


def read_kitti_calib_tr(path: Path) -> Optional[np.ndarray]:
    """``Tr`` (12 values) of a SemanticKITTI ``calib.txt`` as ``(4, 4)``, or None when absent."""
    for line in path.read_text().splitlines():
        k, _, v = line.partition(":")
        if k.strip() == "Tr":
            try:
                vals = [float(x) for x in v.split()]
            except ValueError:
                raise fail(f"non-numeric values {v.strip()!r}", path, None, "Tr") from None
            if len(vals) != 12:
                raise fail(f"Tr needs 12 values, got {len(vals)}", path, None, "Tr")
            m = np.eye(4)
            m[:3, :4] = np.reshape(vals, (3, 4))
            return m
    return None


def _first(paths: list[Path]) -> Optional[Path]:
    return next((p for p in paths if p.is_file()), None)


def _sibling(img: Path, folder: str, name: str) -> list[Path]:
    return [img.parent / name, img.parent.parent / folder / name]


def import_rellis3d(root: str | Path, out: str | Path, split: Optional[str | Path] = None,
                    split_column: Optional[str] = None, test_sequences: tuple[str, ...] = (),
                    keep_no_return: bool = False, distortion: str | list[float] | None = "rellis",
                    link: bool = True) -> Manifest:
    """Convert RELLIS-3D frames under ``root`` into a manifest (see the module doc for frames).

    Args:
        root: the example folder, one sequence folder, or a folder of sequences.
        out: manifest path (``.yaml``) or output folder.
        keep_no_return: keep all-zero LiDAR points (default: dropped, with their labels).
        distortion: ``"rellis"`` (published coefficients), ``"none"``/None, or 5 values / ``"k1,k2,p1,p2,k3"``.
        link: hard-link images into the output when possible (False: copy).
    Returns:
        The written manifest (reloaded, validated): K, distortion, camera_from_vehicle,
        lidar_from_vehicle, the RELLIS ontology, ignore_ids void + sky; frames with image, mask,
        lidar, lidar_labels, timestamp, sequence and (where poses.txt exists) pose.
    Raises:
        OffroadError: no frames, missing calibration, calibration differing between sequences,
            mask ids outside the ontology, label count != point count.
    """
    root = Path(root)
    imgs = sorted(p for p in root.rglob("frame*") if p.suffix.lower() in (".jpg", ".jpeg") and IMAGE_RE.match(p.stem))
    if not imgs:
        raise fail("no RELLIS-3D images found (frameNNNNNN-<sec>_<ms>.jpg)", root)
    if isinstance(distortion, str):
        try:
            distortion = (RELLIS_DISTORTION if distortion == "rellis" else None if distortion in ("none", "")
                          else [float(x) for x in distortion.split(",")])
        except ValueError:
            raise fail(f"expected 'rellis', 'none' or comma-separated numbers, got {distortion!r}",
                       None, None, "--distortion") from None
        if distortion is not None and (len(distortion) not in (4, 5) or not np.all(np.isfinite(distortion))):
            raise fail(f"needs 4 or 5 finite plumb-bob coefficients k1,k2,p1,p2[,k3], got {distortion}",
                       None, None, "--distortion")
    classes, ignore = load_ontology()
    known = np.zeros(65536, bool)
    known[[c.id for c in classes]] = True
    w, h = check_one_size({str(p): image_size(p) for p in imgs})
    lay = output_layout(out)
    K = cam_from_lidar = None
    frames: list[Frame] = []
    poses_cache: dict[Path, Optional[np.ndarray]] = {}
    from skimage import io as skio

    with staged_output(lay) as stage:
        for img in imgs:
            num, sec, ms = IMAGE_RE.match(img.stem).groups()
            seq_dir = img.parent.parent if img.parent.name == "pylon_camera_node" else img.parent
            seq = seq_dir.name
            fid = f"{seq}_{num}"
            calib_dirs = [seq_dir, seq_dir.parent, root, root / "calibration" / seq]
            ci = _first([d / "camera_info.txt" for d in calib_dirs])
            tf = _first([d / "transforms.yaml" for d in calib_dirs])
            if ci is None:
                raise fail("camera_info.txt not found (looked in the sequence folder, the root and calibration/<seq>/)", seq_dir)
            k_i = read_camera_info(ci)
            if K is not None and not np.allclose(K, k_i):
                raise fail("intrinsics differ between sequences (a manifest has one calibration: import them apart)", ci)
            K = k_i
            # images keep their published names (annotation tools refer to them), one folder per sequence
            f = Frame(id=fid, image=lay.rel(lay.data / "images" / seq / img.name), sequence=seq,
                      timestamp=float(sec) + float(ms) / 1000.0)
            place_file(img, stage / "images" / seq / img.name, link=link)
            mpath = _first(_sibling(img, "pylon_camera_node_label_id", img.stem + ".png"))
            if mpath is not None:
                mask = read_pixels(mpath, "mask")
                if mask.shape != (h, w):
                    raise fail(f"mask has shape {mask.shape}, expected ({h}, {w}) ids", mpath)
                bad = np.unique(mask[~known[mask]])
                if bad.size:
                    raise fail(f"mask ids {bad.tolist()} are not in the RELLIS-3D ontology", mpath)
                place_file(mpath, stage / "masks" / f"{fid}.png", link=link)
                f.mask = lay.rel(lay.data / "masks" / f"{fid}.png")
            scan = _first(_sibling(img, "os1_cloud_node_kitti_bin", f"{num}.bin"))
            if scan is not None:
                if tf is None:
                    raise fail("transforms.yaml (LiDAR-camera extrinsic) not found for a frame with a scan", seq_dir)
                c_i = read_lidar_to_camera(tf)
                if cam_from_lidar is not None and not np.allclose(cam_from_lidar, c_i):
                    raise fail("extrinsics differ between sequences (import them apart)", tf)
                cam_from_lidar = c_i
                if scan.stat().st_size % 16:
                    raise fail("size is not a multiple of 16 bytes (float32 x y z intensity)", scan)
                pts = np.fromfile(scan, np.float32).reshape(-1, 4)
                keep = np.ones(len(pts), bool) if keep_no_return else ~(pts[:, :3] == 0).all(1)
                write_bytes(stage / "lidar" / f"{fid}.bin", pts[keep].tobytes())
                f.lidar = lay.rel(lay.data / "lidar" / f"{fid}.bin")
                lab_p = _first(_sibling(img, "os1_cloud_node_semantickitti_label_id", f"{num}.label"))
                if lab_p is not None:
                    lab = np.fromfile(lab_p, np.uint32)
                    if lab.size != len(pts):
                        raise fail(f"{lab.size} labels for {len(pts)} points in {scan.name}", lab_p)
                    write_bytes(stage / "lidar" / f"{fid}.label", lab[keep].tobytes())
                    f.lidar_labels = lay.rel(lay.data / "lidar" / f"{fid}.label")
            pp = seq_dir / "poses.txt"
            if pp not in poses_cache:
                poses_cache[pp] = None
                if pp.is_file():
                    P = read_kitti_poses(pp)
                    cal = seq_dir / "calib.txt"
                    tr = read_kitti_calib_tr(cal) if cal.is_file() else None
                    if tr is not None:
                        P = np.linalg.inv(tr) @ P @ tr
                    poses_cache[pp] = P @ LIDAR_FROM_VEHICLE
            P = poses_cache[pp]
            if P is not None:
                if int(num) >= len(P):
                    raise fail(f"no pose line for scan {num} ({len(P)} lines)", pp)
                with from_source(pp, {"matrix": f"line {int(num) + 1} (pose)"}):
                    f.pose = Pose(matrix=P[int(num)].tolist())
            frames.append(f)
        apply_split(frames, read_split_file(split, split_column) if split else None, test_sequences,
                    str(split) if split else "--test-sequences")
        with from_source(ci, {"K": "fx fy cx cy (K)"}):
            cal = Calibration(image_size=(w, h), K=K, distortion=list(distortion) if distortion else None)
        if cam_from_lidar is not None:
            cal.camera_from_vehicle = (cam_from_lidar @ LIDAR_FROM_VEHICLE).tolist()
            cal.lidar_from_vehicle = LIDAR_FROM_VEHICLE.tolist()
        m = Manifest(dataset="rellis3d", calibration=cal, classes=classes, ignore_ids=ignore, frames=frames)
    return write_manifest(m, lay)
