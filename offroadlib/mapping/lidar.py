"""LiDAR label transfer and per-cluster height analysis (paper Sec. IV-C, Fig. 9).

Label transfer: each LiDAR point is mapped into the camera, and the point takes the label and the
similarity of the segmented pixel nearest to its projection. Every point falls in exactly one of
five bins, and the counts add up::

    n_in = invalid + behind + outside + unsegmented + labelled

``invalid`` are non-finite points and ``(0, 0, 0)`` no-return points, ``behind`` have camera
``z <= min_depth``, ``outside`` project outside the image, ``unsegmented`` land on pixels whose label
is -1 or that are not ``valid``.

Height analysis. Local ground (our choice; the paper does not say): the points are binned into
``cell`` x ``cell`` m columns of the LiDAR/vehicle frame (z up); each column's low surface is the
``percentile``-th percentile of its z, and the ground is the grey-scale morphological *opening*
of that surface (a minimum filter then a maximum filter over the ``(2r+1)^2`` columns within
``radius`` m, empty columns ignored), as in progressive morphological ground filters. The opening
removes objects narrower than the window (bushes, tree crowns with ground returns around them),
keeps planes and slopes exact (a plain neighbourhood minimum would sink by slope x radius) and never
lies above a column's own low surface. A point's height is its z minus that ground (or its plain
z with ``reference="vehicle"``). Per label we report point heights, and per (cell, label) with at
least ``min_points`` points the mean and the variance of height: the quantities of the paper's box
plots (flat road: low variance; vegetation: high, tall).
A grid with ``np.bincount`` is used instead of KD-tree neighbourhoods: it is exact for cells and
needs no Python loop over points.

Examples:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> xy = rng.uniform(-5, 5, (2000, 2))
    >>> lab = (xy[:, 0] > 0).astype(int)                     # label 1: a rough 0.5 m high patch
    >>> z = np.where(lab == 1, 0.5 * rng.random(2000), 0.0)
    >>> s = height_stats(np.c_[xy, z], lab)
    >>> bool(np.median(s[1]["cell_var"]) > np.median(s[0]["cell_var"]))
    True
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from scipy import ndimage

from ..checks import check_shape
from .geometry import CameraModel, project_points
from ..data.transforms import as_points, transform_points

__all__ = ["LabelTransfer", "segmentation_arrays", "transfer_labels", "local_ground", "height_stats",
           "plot_height_boxes", "plot_height_figure"]

# status codes of LabelTransfer.status
LABELLED, INVALID, BEHIND, OUTSIDE, UNSEGMENTED = 0, 1, 2, 3, 4


def segmentation_arrays(seg: Any, shape: Optional[tuple[int, int]] = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalise a segmentation to ``labels (H, W) int64``, ``similarity (H, W) float32``, ``valid (H, W) bool``.

    ``seg`` is an ``(H, W)`` label array (similarity 1, valid = labels >= 0), a tuple
    ``(labels, similarity, valid)``, a mapping or an object with ``labels`` / ``similarity`` / ``valid``.
    """
    if isinstance(seg, (np.ndarray, list)):
        labels, sim, valid = np.asarray(seg), None, None
    elif isinstance(seg, tuple):
        labels, sim, valid = (tuple(seg) + (None, None))[:3]
    elif isinstance(seg, Mapping):
        labels, sim, valid = seg["labels"], seg.get("similarity"), seg.get("valid")
    else:
        labels, sim, valid = seg.labels, getattr(seg, "similarity", None), getattr(seg, "valid", None)
    labels = np.asarray(labels).astype(np.int64, copy=False)
    if labels.ndim != 2:
        raise ValueError(f"segmentation labels: expected shape (H, W), got {labels.shape}")
    if shape is not None and labels.shape != tuple(shape):
        raise ValueError(f"segmentation labels: expected shape {tuple(shape)} (image H, W), got {labels.shape}")
    sim = np.ones(labels.shape, np.float32) if sim is None else np.asarray(sim, dtype=np.float32)
    check_shape(sim, labels.shape, "segmentation similarity")
    if valid is None:
        return labels, sim, labels >= 0
    valid = np.asarray(valid, dtype=bool)
    check_shape(valid, labels.shape, "segmentation valid")
    return labels, sim, valid & (labels >= 0)


@dataclass
class LabelTransfer:
    """Result of :func:`transfer_labels` for ``N`` points.

    Attributes:
        labels ``(N,)`` int64 (-1 unless labelled), similarity ``(N,)`` float32 (NaN unless labelled),
        uv ``(N, 2)`` float64 projections (NaN behind the camera), status ``(N,)`` int8 codes
        (0 labelled, 1 invalid, 2 behind, 3 outside, 4 unsegmented), counts: dict of the bins;
        points_world ``(M, 3)`` and labels_world ``(M,)``: the labelled points carried into the world
        frame with their cluster ids (set by ``SemanticMap.add_frame_lidar``; None otherwise).
    """

    labels: np.ndarray
    similarity: np.ndarray
    uv: np.ndarray
    status: np.ndarray
    counts: dict = field(default_factory=dict)
    points_world: Optional[np.ndarray] = None
    labels_world: Optional[np.ndarray] = None

    @property
    def labelled(self) -> np.ndarray:
        """``(N,)`` bool mask of labelled points."""
        return self.status == LABELLED


def transfer_labels(points: Any, seg: Any, cam: CameraModel, camera_from_points: Optional[np.ndarray] = None,
                    min_depth: float = 0.1) -> LabelTransfer:
    """Give each point ``(N, 3+)`` the label and similarity of the pixel under its projection.

    Args:
        points: ``(N, 3+)`` xyz (extra columns ignored) in the frame ``camera_from_points`` maps from;
            by default the LiDAR frame (``cam.camera_from_lidar``).
        seg: segmentation (see :func:`segmentation_arrays`) of the camera image ``(H, W)``.
        min_depth: points with camera ``z <= min_depth`` count as behind.

    Returns:
        :class:`LabelTransfer`; ``counts`` has n_in, invalid, behind, outside, unsegmented, labelled.
    """
    p = as_points(points)
    labels_img, sim_img, valid_img = segmentation_arrays(seg, (cam.height, cam.width))
    c_from_p = cam.camera_from_lidar if camera_from_points is None else camera_from_points
    xyz = p[:, :3]
    invalid = ~np.all(np.isfinite(xyz), axis=1) | np.all(xyz == 0, axis=1)
    pc = transform_points(c_from_p, np.where(invalid[:, None], 0.0, xyz))
    uv, front, inside = project_points(pc, cam, min_depth=min_depth)
    front &= ~invalid
    inside &= ~invalid
    n = p.shape[0]
    status = np.full(n, OUTSIDE, np.int8)
    status[~front] = BEHIND
    status[invalid] = INVALID
    col = np.zeros(n, np.int64)
    row = np.zeros(n, np.int64)
    col[inside] = np.rint(uv[inside, 0]).astype(np.int64)
    row[inside] = np.rint(uv[inside, 1]).astype(np.int64)
    seg_ok = inside & valid_img[row, col]
    status[inside & ~seg_ok] = UNSEGMENTED
    status[seg_ok] = LABELLED
    labels = np.where(seg_ok, labels_img[row, col], -1)
    sim = np.where(seg_ok, sim_img[row, col], np.nan).astype(np.float32)
    names = {LABELLED: "labelled", INVALID: "invalid", BEHIND: "behind", OUTSIDE: "outside", UNSEGMENTED: "unsegmented"}
    counts = {"n_in": int(n)}
    counts.update({names[k]: int(v) for k, v in zip(range(5), np.bincount(status, minlength=5))})
    return LabelTransfer(labels=labels, similarity=sim, uv=uv, status=status, counts=counts)


def local_ground(points: Any, cell: float = 0.5, radius: float = 2.0, percentile: float = 10.0) -> np.ndarray:
    """Local ground height ``(N,)`` under each point ``(N, 3+)`` (z up): see the module docstring."""
    p = as_points(points)
    if p.shape[0] == 0:
        return np.zeros(0)
    if cell <= 0 or radius < 0 or not 0 <= percentile <= 100:
        raise ValueError(f"need cell > 0, radius >= 0, 0 <= percentile <= 100; got {cell}, {radius}, {percentile}")
    ij = np.floor(p[:, :2] / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    nx, ny = ij.max(axis=0) + 1
    flat = ij[:, 0] * ny + ij[:, 1]
    order = np.lexsort((p[:, 2], flat))
    cells, start, count = np.unique(flat[order], return_index=True, return_counts=True)
    low = p[order, 2][start + np.floor(percentile / 100.0 * (count - 1)).astype(np.int64)]
    grid = np.full(nx * ny, np.inf)
    grid[cells] = low
    size = 2 * int(np.ceil(radius / cell)) + 1
    eroded = ndimage.minimum_filter(grid.reshape(nx, ny), size=size, mode="constant", cval=np.inf)
    e = np.where(np.isfinite(eroded), eroded, -np.inf)
    opened = ndimage.maximum_filter(e, size=size, mode="constant", cval=-np.inf)
    return opened.ravel()[flat]


def height_stats(points: Any, labels: Any, ids: Optional[Sequence[int]] = None, cell: float = 0.5,
                 reference: str = "local", min_points: int = 8, radius: float = 2.0,
                 percentile: float = 10.0) -> dict[int, dict[str, Any]]:
    """Per-label height statistics of labelled points.

    Args:
        points: ``(N, 3+)`` in a z-up frame (LiDAR or vehicle); labels: ``(N,)`` int, -1 ignored.
        ids: labels to report (default: all present); cell: grid cell (m) of the per-cell statistics.
        reference: ``"local"`` (height above :func:`local_ground`, computed on all points) or
            ``"vehicle"`` (plain z of the frame).

    Returns:
        ``{id: {"height": (n,) point heights, "cell_mean": (c,), "cell_var": (c,), "n_points": n,
        "n_cells": c}}`` over cells with at least ``min_points`` points of that label.
    """
    p = as_points(points)
    lab = np.asarray(labels).astype(np.int64)
    check_shape(lab, (p.shape[0],), "labels")
    if reference == "local":
        h = p[:, 2] - local_ground(p, cell, radius, percentile)
    elif reference == "vehicle":
        h = p[:, 2].copy()
    else:
        raise ValueError(f"reference must be 'local' or 'vehicle', got {reference!r}")
    ids = sorted(int(i) for i in np.unique(lab[lab >= 0])) if ids is None else [int(i) for i in ids]
    keep = np.isin(lab, ids) & np.isfinite(h)
    p, lab, h = p[keep], lab[keep], h[keep]
    sorted_ids = sorted(set(ids))
    li = np.searchsorted(np.asarray(sorted_ids, dtype=np.int64), lab)
    out: dict[int, dict[str, Any]] = {}
    if p.shape[0]:
        ij = np.floor(p[:, :2] / cell).astype(np.int64)
        ij -= ij.min(axis=0)
        _, flat = np.unique(ij[:, 0] * (ij[:, 1].max() + 1) + ij[:, 1], return_inverse=True)
        nl = len(sorted_ids)
        key = flat * nl + li
        size = (flat.max() + 1) * nl
        cnt = np.bincount(key, minlength=size)
        s1 = np.bincount(key, h, minlength=size)
        s2 = np.bincount(key, h * h, minlength=size)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / cnt
            var = np.maximum(s2 / cnt - mean ** 2, 0.0)
        ok = (cnt >= min_points).reshape(-1, nl)
        mean, var = mean.reshape(-1, nl), var.reshape(-1, nl)
    for i in ids:
        k = sorted_ids.index(i)
        sel = lab == i
        if p.shape[0]:
            cm, cv = mean[ok[:, k], k], var[ok[:, k], k]
        else:
            cm = cv = np.zeros(0)
        out[i] = {"height": h[sel], "cell_mean": cm, "cell_var": cv, "n_points": int(sel.sum()),
                  "n_cells": int(cm.size)}
    return out
