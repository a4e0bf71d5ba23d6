"""LiDAR scans and their per-point labels as the manifest names them: ``.bin`` (float32 x y z
intensity, KITTI / RELLIS-3D), ``.npy`` ``(N, 3+)``, ``.ply`` / ``.pcd`` (open3d); labels ``.label``
(uint32, the low 16 bits are the class) or ``.npy`` ``(N,)``. Errors name the file, record and field.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import fail

__all__ = ["LIDAR_SUFFIXES", "LABEL_SUFFIXES", "read_lidar", "read_lidar_labels"]

LIDAR_SUFFIXES = (".bin", ".npy", ".ply", ".pcd")
LABEL_SUFFIXES = (".label", ".npy")


def read_lidar(path: Path, record: Optional[str] = None) -> np.ndarray:
    """Read a scan as ``(N, 4)`` float32 ``x y z intensity`` (intensity 0 where the format has none)."""
    field = "lidar"
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    suf = path.suffix.lower()
    if suf == ".bin":
        size = path.stat().st_size
        if size % 16:
            raise fail(f"{path} is {size} bytes, not a multiple of 16 (float32 x y z intensity)", None, record, field)
        pts = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    elif suf == ".npy":
        try:
            a = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise fail(f"cannot read {path} ({type(exc).__name__}: {exc})", None, record, field) from None
        if a.ndim != 2 or a.shape[1] < 3:
            raise fail(f"{path} has shape {a.shape}, expected (N, 3+)", None, record, field)
        pts = np.zeros((a.shape[0], 4), np.float32)
        pts[:, : min(4, a.shape[1])] = a[:, :4]
    elif suf in (".ply", ".pcd"):
        import open3d as o3d

        pc = o3d.io.read_point_cloud(str(path))
        xyz = np.asarray(pc.points, dtype=np.float32)
        if xyz.shape[0] == 0 and path.stat().st_size > 0:
            raise fail(f"open3d read no points from {path}", None, record, field)
        pts = np.zeros((xyz.shape[0], 4), np.float32)
        pts[:, :3] = xyz
        if pc.has_colors():
            pts[:, 3] = np.asarray(pc.colors)[:, 0]
    else:
        raise fail(f"unknown LiDAR format '{suf}'", None, record, field)
    if not np.all(np.isfinite(pts[:, :3])):
        bad = int((~np.isfinite(pts[:, :3]).all(1)).sum())
        raise fail(f"{path} has {bad} points with non-finite coordinates", None, record, field)
    return pts


def read_lidar_labels(path: Path, record: Optional[str] = None) -> np.ndarray:
    """Read per-point labels ``(N,)`` int32 (``.label``: uint32, low 16 bits are the class)."""
    field = "lidar_labels"
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    if path.suffix.lower() == ".label":
        size = path.stat().st_size
        if size % 4:
            raise fail(f"{path} is {size} bytes, not a multiple of 4 (uint32)", None, record, field)
        return (np.fromfile(path, dtype=np.uint32) & 0xFFFF).astype(np.int32)
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise fail(f"cannot read {path} ({type(exc).__name__}: {exc})", None, record, field) from None
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
        raise fail(f"{path} must hold (N,) integers, has {a.dtype} {a.shape}", None, record, field)
    return a.astype(np.int32)


# ------------------------------------------------------------------------------------------------
