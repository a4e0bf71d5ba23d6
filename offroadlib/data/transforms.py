"""Rigid transforms: quaternions ``[w, x, y, z]``, ``(4, 4)`` ``a_from_b`` matrices, points ``(N, 3)``.

``a_from_b`` maps points of frame b to frame a (``p_a = a_from_b @ p_b``); the frames are named in
:mod:`offroadlib.mapping.geometry` and ``docs/CONVENTIONS.md``. The manifest checks its calibration and poses
with :func:`check_rigid`; geometry, LiDAR and mapping build on the rest.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..checks import check_shape

__all__ = ["check_rigid", "quat_to_matrix", "matrix_to_quat", "make_transform", "pose_matrix", "invert_transform",
           "transform_points", "as_points", "affine", "RIGID_TOL"]

RIGID_TOL = 1e-4


def check_rigid(m: Any, name: str = "transform") -> np.ndarray:
    """Return ``m`` as a (4, 4) float64 rigid transform or raise ``ValueError`` saying why."""
    a = np.asarray(m, dtype=np.float64)
    if a.shape != (4, 4):
        raise ValueError(f"{name} must be 4x4, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite entries")
    if not np.allclose(a[3], [0, 0, 0, 1], atol=1e-9):
        raise ValueError(f"{name} last row must be [0, 0, 0, 1], got {a[3].tolist()}")
    r = a[:3, :3]
    err = np.abs(r.T @ r - np.eye(3)).max()
    if err > RIGID_TOL or np.linalg.det(r) < 0:
        raise ValueError(f"{name} is not rigid (rotation part not orthonormal with det +1; |R^T R - I| = {err:.2e})")
    return a


def quat_to_matrix(q: Any) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` ``(4,)`` or ``(N, 4)`` -> rotation ``(3, 3)`` or ``(N, 3, 3)``.

    Raises:
        ValueError: wrong shape or a zero quaternion.

    Examples:
        >>> np.round(quat_to_matrix([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]), 6).tolist()
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    q = np.asarray(q, dtype=np.float64)
    check_shape(q, (4,) if q.ndim == 1 else ("N", 4), "quaternion [w, x, y, z]")
    if np.any(np.linalg.norm(q.reshape(-1, 4), axis=1) < 1e-12):
        raise ValueError("quaternion [w, x, y, z] has zero norm")
    return Rotation.from_quat(q, scalar_first=True).as_matrix()


def matrix_to_quat(r: Any) -> np.ndarray:
    """Rotation ``(3, 3)`` / ``(N, 3, 3)`` (or a ``(4, 4)`` transform) -> ``[w, x, y, z]`` with ``w >= 0``.

    Examples:
        >>> np.round(matrix_to_quat(np.eye(3)), 6).tolist()
        [1.0, 0.0, 0.0, 0.0]
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-2:] == (4, 4):
        r = r[..., :3, :3]
    check_shape(r, (3, 3) if r.ndim == 2 else ("N", 3, 3), "rotation")
    q = Rotation.from_matrix(r).as_quat(scalar_first=True)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def make_transform(rotation: Any, translation: Any) -> np.ndarray:
    """``(4, 4)`` transform from a rotation ``(3, 3)`` and a translation ``(3,)``."""
    r = np.asarray(rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    check_shape(r, (3, 3), "rotation")
    check_shape(t, (3,), "translation")
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = t
    return m


def pose_matrix(position: Any, quaternion: Any) -> np.ndarray:
    """``(4, 4)`` transform from a position ``(3,)`` and a quaternion ``[w, x, y, z]``."""
    q = np.asarray(quaternion, dtype=np.float64)
    return make_transform(quat_to_matrix(q / np.linalg.norm(q)), position)


def invert_transform(t: Any) -> np.ndarray:
    """Inverse of a rigid ``(4, 4)`` transform (``b_from_a`` from ``a_from_b``), exact: ``[R^T, -R^T t]``."""
    m = check_rigid(t, "transform")
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def affine(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``p @ a.T + b`` for points ``(N, d)``; einsum (i: output axis, j: input axis, n: point), which
    on a loaded machine is many times faster than a BLAS call for so thin a product."""
    return np.einsum("ij,nj->ni", a, p) + b


def as_points(points: Any, name: str = "points") -> np.ndarray:
    """``points`` as an ``(N, 3+)`` float64 array, or ``ValueError`` saying what came."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise ValueError(f"{name}: expected shape (N, 3+), got {p.shape}")
    return p


def transform_points(a_from_b: Any, points_b: Any) -> np.ndarray:
    """Map points ``(N, 3+)`` from frame b to frame a; returns ``(N, 3)`` float64 (extra columns dropped)."""
    m = np.asarray(a_from_b, dtype=np.float64)
    check_shape(m, (4, 4), "transform")
    p = as_points(points_b)
    return affine(m[:3, :3], m[:3, 3], p[:, :3])
