"""ORFD adapter: image, dense depth (uint16, metres = value / 256), calibration.

Layout: ``<seq>/image_data/<ts>.png``, ``<seq>/dense_depth/<ts>.png``, ``<seq>/calib/<ts>.txt``
(optional ``<seq>/lidar_data/<ts>.bin``), under ``root`` directly or under ``training/``,
``validation/``, ``testing/`` (split train / none / test). ``<ts>`` is the time in ms.

Calibration (``key: values`` lines): ``cam_K`` (row-major 3x3), ``cam_RT`` (row-major 4x4),
``lidar_R`` (3x3, levels the LiDAR), ``lidar_T`` (3): ``p_cam = cam_RT [lidar_R p_lidar + lidar_T; 1]``.
``cam_RT`` therefore maps a levelled LiDAR frame L to the camera. In L the camera's optical axis
is +y, its right +x and its down -z (read off cam_RT: x right, y forward, z up; the dataset README
calls x "left"), so the vehicle frame is L turned to REP-103 axes (x forward, y left, z up), origin
at the LiDAR, ground at z of about -1.70 m:
``camera_from_vehicle = cam_RT @ L_from_vehicle``, ``lidar_from_vehicle = inv([lidar_R | lidar_T]) @ L_from_vehicle``.
Depth is the camera z of the pixel (``K^-1 [u, v, 1] * depth`` lies on the ground plane), written
as ``depth: {path, scale: 256}``. The shipped examples carry no freespace labels (no masks).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ...errors import fail
from ..manifest import Manifest
from ..records import Calibration, Depth, Frame
from ._common import (apply_split, check_one_size, image_size, output_layout, place_file, read_split_file,
                      from_source, rigid, staged_output, write_manifest)

__all__ = ["read_orfd_calib", "orfd_calibration", "import_orfd", "L_FROM_VEHICLE", "DEPTH_SCALE"]

DEPTH_SCALE = 256.0
#: vehicle (x forward, y left, z up) -> levelled ORFD LiDAR frame (x right, y forward, z up)
L_FROM_VEHICLE = np.array([[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
SPLIT_DIRS = {"training": "train", "testing": "test", "validation": None}


def read_orfd_calib(path: Path) -> dict[str, np.ndarray]:
    """Parse ``key: v1 v2 ...`` lines; checks cam_K (9 values) and cam_RT (16 values)."""
    out: dict[str, np.ndarray] = {}
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        k, sep, v = line.partition(":")
        if not sep:
            raise fail(f"expected 'key: values', got {line!r}", path, f"line {i}")
        try:
            out[k.strip()] = np.array(v.split(), dtype=np.float64)
        except ValueError:
            raise fail(f"non-numeric values {v.strip()!r}", path, f"line {i}", k.strip()) from None
        if not np.all(np.isfinite(out[k.strip()])):
            raise fail(f"non-finite values {v.strip()!r}", path, f"line {i}", k.strip())
    for k, n in (("cam_K", 9), ("cam_RT", 16)):
        if k not in out or out[k].size != n:
            raise fail(f"needs {n} values", path, None, k)
    return out


def orfd_calibration(c: dict[str, np.ndarray], size: tuple[int, int]) -> Calibration:
    """Manifest calibration from a parsed ORFD calib (see the module doc for the frames)."""
    K = c["cam_K"].reshape(3, 3)
    cal = Calibration(image_size=size, K=K.tolist(),
                      camera_from_vehicle=(c["cam_RT"].reshape(4, 4) @ L_FROM_VEHICLE).tolist())
    if "lidar_R" in c and c["lidar_R"].size == 9:
        t = c["lidar_T"] if "lidar_T" in c and c["lidar_T"].size == 3 else np.zeros(3)
        R = c["lidar_R"].reshape(3, 3)
        u, _, vt = np.linalg.svd(R)  # re-orthonormalise the 6-digit rotation
        cal.lidar_from_vehicle = (np.linalg.inv(rigid(u @ vt, t)) @ L_FROM_VEHICLE).tolist()
    return cal


def _seq_dirs(root: Path) -> list[tuple[Path, Optional[str]]]:
    out = []
    for sub, split in SPLIT_DIRS.items():
        if (root / sub).is_dir():
            out += [(d, split) for d in sorted((root / sub).iterdir()) if (d / "image_data").is_dir()]
    if (root / "image_data").is_dir():
        out.append((root, None))
    out += [(d, None) for d in sorted(root.iterdir()) if d.is_dir() and (d / "image_data").is_dir()]
    return out


def import_orfd(root: str | Path, out: str | Path, split: Optional[str | Path] = None,
                split_column: Optional[str] = None, test_sequences: tuple[str, ...] = (), link: bool = True) -> Manifest:
    """Convert ORFD sequences under ``root`` into a manifest with depth and calibration.

        link: hard-link images into the output when possible (False: copy).
    Returns:
        The written manifest (validated): K, camera_from_vehicle, lidar_from_vehicle; frames with
        image, depth (scale 256), timestamp (s), sequence, split (from training/testing folders,
        ``split`` or ``test_sequences``).
    Raises:
        OffroadError: no frames, a frame without calib or depth, calibration differing between frames.
    """
    root = Path(root)
    if not root.is_dir():
        raise fail("dataset folder not found", root, None, "--root")
    seqs = _seq_dirs(root)
    if not seqs:
        raise fail("no ORFD sequence found (expected <seq>/image_data/<ts>.png)", root)
    items = [(seq, sp, img) for seq, sp in seqs for img in sorted((seq / "image_data").glob("*.png"))]
    w, h = check_one_size({str(i): image_size(i) for _, _, i in items})
    lay = output_layout(out)
    calib = calib_file = None
    frames: list[Frame] = []
    with staged_output(lay) as stage:
        for seq, sp, img in items:
            ts = img.stem
            fid = f"{seq.name}_{ts}"
            cpath, dpath = seq / "calib" / f"{ts}.txt", seq / "dense_depth" / f"{ts}.png"
            for p, what in ((cpath, "calibration"), (dpath, "dense depth")):
                if not p.is_file():
                    raise fail(f"{what} file missing for image {img.name}", p)
            c = read_orfd_calib(cpath)
            if calib is None:
                calib, calib_file = c, cpath
            elif any(k not in c or not np.allclose(calib[k], c[k]) for k in ("cam_K", "cam_RT", "lidar_R")
                     if k in calib):
                raise fail(f"calibration differs from {calib_file} (a manifest has one calibration)", cpath)
            dw, dh = image_size(dpath)
            if (dw, dh) != (w, h):
                raise fail(f"depth is {dw}x{dh}, images are {w}x{h}", dpath)
            # files keep their published names (annotation tools refer to them), one folder per sequence
            place_file(img, stage / "images" / seq.name / img.name, link=link)
            place_file(dpath, stage / "depth" / seq.name / dpath.name, link=link)
            f = Frame(id=fid, image=lay.rel(lay.data / "images" / seq.name / img.name), sequence=seq.name, split=sp,
                      depth=Depth(path=lay.rel(lay.data / "depth" / seq.name / dpath.name), scale=DEPTH_SCALE))
            try:
                f.timestamp = int(ts) / 1000.0
            except ValueError:
                pass
            lid = seq / "lidar_data" / f"{ts}.bin"
            if lid.is_file():
                if lid.stat().st_size % 16:
                    raise fail(f"size {lid.stat().st_size} is not a multiple of 16 bytes (float32 x y z intensity)", lid)
                place_file(lid, stage / "lidar" / f"{fid}.bin", link=link)
                f.lidar = lay.rel(lay.data / "lidar" / f"{fid}.bin")
            frames.append(f)
        apply_split(frames, read_split_file(split, split_column) if split else None, test_sequences,
                    str(split) if split else "--test-sequences")
        with from_source(calib_file, {"K": "cam_K", "camera_from_vehicle": "cam_RT", "lidar_from_vehicle": "lidar_R"}):
            cal = orfd_calibration(calib, (w, h))
        m = Manifest(dataset="orfd", calibration=cal, frames=frames)
    return write_manifest(m, lay)
