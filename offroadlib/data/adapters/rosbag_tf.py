"""Poses from a bag: time-interpolated odometry and a small tf tree (``/tf`` and ``/tf_static``).

Interpolation is linear in position and spherical-linear in rotation (scipy's ``Slerp``) between
the two samples around a time; a time before the first or after the last sample, or in a gap longer
than ``max_gap``, has no pose (None): a guessed pose would put labels in the wrong cells.

Examples:
    >>> t = np.array([0, 10]); p = np.array([[0., 0, 0], [10, 0, 0]]); q = np.array([[1., 0, 0, 0]] * 2)
    >>> [None if m is None else m[0, 3] for m in interpolate_poses(t, p, q, np.array([5, 20]), max_gap=100)]
    [np.float64(5.0), None]
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

__all__ = ["interpolate_poses", "TfTree"]


def _matrix(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(q_wxyz)[[1, 2, 3, 0]]).as_matrix()
    m[:3, 3] = p
    return m


def interpolate_poses(times: np.ndarray, positions: np.ndarray, quats_wxyz: np.ndarray, at: np.ndarray,
                      max_gap: float = np.inf) -> list[Optional[np.ndarray]]:
    """``(4, 4)`` poses at times ``at (F,)`` from samples ``times (N,)``, ``positions (N, 3)``, ``quats (N, 4)``
    ``[w, x, y, z]`` (any order; duplicates keep the first); None outside the samples or across a gap > ``max_gap``."""
    from scipy.spatial.transform import Rotation, Slerp

    order = np.argsort(times, kind="stable")
    t, keep = np.unique(np.asarray(times)[order], return_index=True)
    p, q = np.asarray(positions)[order][keep], np.asarray(quats_wxyz)[order][keep]
    out: list[Optional[np.ndarray]] = []
    if len(t) == 1:
        return [_matrix(p[0], q[0]) if a == t[0] else None for a in at]
    slerp = Slerp(t.astype(np.float64), Rotation.from_quat(q[:, [1, 2, 3, 0]]))
    for a in np.asarray(at):  # one lookup per frame
        if a < t[0] or a > t[-1]:
            out.append(None)
            continue
        j = int(np.clip(np.searchsorted(t, a, side="right") - 1, 0, len(t) - 2))
        if t[j + 1] - t[j] > max_gap:
            out.append(None)
            continue
        w = (a - t[j]) / (t[j + 1] - t[j])
        m = np.eye(4)
        m[:3, :3] = slerp([float(a)]).as_matrix()[0]
        m[:3, 3] = (1 - w) * p[j] + w * p[j + 1]
        out.append(m)
    return out


class TfTree:
    """Edges ``parent -> child`` (each child has one parent), static or time series; poses by composition."""

    def __init__(self) -> None:
        self.parent: dict[str, str] = {}
        self.static: dict[str, np.ndarray] = {}
        self.series: dict[str, tuple[list, list, list]] = {}

    def add(self, parent: str, child: str, t: np.ndarray, q: np.ndarray, stamp: int = 0, static: bool = False) -> None:
        """Add ``parent_from_child`` (translation ``t (3,)``, quaternion ``q [w, x, y, z]``) at ``stamp`` ns."""
        self.parent[child] = parent
        if static:
            self.static[child] = _matrix(t, q)
        else:
            s = self.series.setdefault(child, ([], [], []))
            s[0].append(int(stamp))
            s[1].append(np.asarray(t, float))
            s[2].append(np.asarray(q, float))

    def frames(self) -> list[str]:
        return sorted(set(self.parent) | set(self.parent.values()))

    def _edge(self, child: str, stamp: int) -> Optional[np.ndarray]:
        if child in self.static:
            return self.static[child]
        t, p, q = self.series[child]
        if len(t) == 1:  # a transform published once stands for all times
            return _matrix(p[0], q[0])
        return interpolate_poses(np.asarray(t), np.asarray(p), np.asarray(q), np.array([stamp]))[0]

    def chain(self, frame: str, stamp: int) -> Optional[tuple[str, np.ndarray]]:
        """``(root, root_from_frame)`` at ``stamp``, None when an edge has no value then."""
        m, f, seen = np.eye(4), frame, set()
        while f in self.parent and f not in seen:
            seen.add(f)
            e = self._edge(f, stamp)
            if e is None:
                return None
            m = e @ m
            f = self.parent[f]
        return f, m

    def pose(self, frame: str, stamp: int) -> Optional[np.ndarray]:
        """``root_from_frame`` (the frame's pose in the root of its tree) or None."""
        if frame not in self.parent:
            return None
        c = self.chain(frame, stamp)
        return None if c is None else c[1]

    def relative(self, target: str, source: str, stamp: int) -> Optional[np.ndarray]:
        """``target_from_source`` through their common root, or None when they are not connected."""
        a, b = self.chain(target, stamp), self.chain(source, stamp)
        if a is None or b is None or a[0] != b[0]:
            return None
        return np.linalg.inv(a[1]) @ b[1]
