"""A drive's BEV map as named layers, laid out as ROS ``grid_map`` stores them (one-to-one conversion).

:class:`LayeredMap` accumulates, over a :class:`~offroadlib.mapping.bev.BevGrid`, the label votes of a
:class:`~offroadlib.mapping.bev.SemanticMap` and, from every LiDAR point that lands in a cell, the
running sums of its world height (``z``) and of its square. :meth:`LayeredMap.layers` reads out
``label``, ``confidence``, ``votes_<k>`` (one per cluster), and with LiDAR ``elevation`` (mean
height), ``elevation_variance`` and ``point_count``. Memory is fixed by the grid (no point is kept).

Layout (``docs/grid_map.md`` has the full field mapping): every layer is a float32 array
``(size_x, size_y)`` indexed like a ``grid_map::GridMap`` matrix: index ``(i, j)`` is the cell
whose centre is ``position + (length_x / 2 - (i + 0.5) r, length_y / 2 - (j + 0.5) r)``: ``i``
grows towards -x, ``j`` towards -y, ``(0, 0)`` the +x/+y corner. Unknown cells are NaN, as in
grid_map. So ``GridMap.data[layer]`` (a ``Float32MultiArray`` with dims ``column_index`` (size_y)
and ``row_index`` (size_x), column-major) is ``layer.ravel(order="F")``; :func:`grid_map_message`
builds that message as a dict. Our :class:`BevGrid` arrays ``(H, W)`` (row = +y, column = +x) map
to it by :func:`to_grid_map_layout`: ``A[::-1, ::-1].T``.

Examples:
    >>> a = np.arange(6.0).reshape(2, 3)          # BevGrid (H=2 rows along y, W=3 columns along x)
    >>> g = to_grid_map_layout(a); g.shape       # (size_x, size_y)
    (3, 2)
    >>> bool(g[0, 0] == a[-1, -1]), bool(np.array_equal(from_grid_map_layout(g), a))   # (0, 0): +x/+y corner
    (True, True)
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..errors import fail
from ..data.transforms import invert_transform, transform_points
from ..io import write_npz
from .bev import BevGrid, SemanticMap

__all__ = ["LayeredMap", "to_grid_map_layout", "from_grid_map_layout", "grid_map_message", "save_layers",
           "load_layers", "MAX_CELLS"]

MAX_CELLS = 40_000_000  # a bigger grid is refused (say --cell larger): votes alone would need GBs


def to_grid_map_layout(a: np.ndarray) -> np.ndarray:
    """``(H, W)`` BevGrid array (row = +y, column = +x) -> ``(size_x, size_y)`` grid_map matrix."""
    return np.ascontiguousarray(np.asarray(a)[::-1, ::-1].T)


def from_grid_map_layout(g: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_grid_map_layout`."""
    return np.ascontiguousarray(np.asarray(g).T[::-1, ::-1])


class LayeredMap:
    """Votes per cluster plus LiDAR height statistics over ``grid``; ``n_labels`` clusters."""

    def __init__(self, grid: BevGrid, n_labels: int) -> None:
        if grid.width * grid.height > MAX_CELLS:
            raise fail(f"a {grid.width} x {grid.height} grid ({grid.width * grid.height / 1e6:.0f} M cells) is too big "
                       f"(at most {MAX_CELLS / 1e6:.0f} M): choose a larger --cell", None, None, "--cell")
        self.grid = grid
        self.semantic = SemanticMap(grid, n_labels)
        n = grid.width * grid.height
        self.z_sum = np.zeros(n, np.float64)
        self.z_sq = np.zeros(n, np.float64)
        self.n_points = np.zeros(n, np.int64)

    @property
    def n_labels(self) -> int:
        return self.semantic.n_labels

    def add_heights(self, points_world: np.ndarray) -> int:
        """Add world points ``(N, 3+)`` to the height statistics; returns how many landed in the grid."""
        p = np.asarray(points_world)
        flat, ok = self.grid.index(p[:, :2])
        z = p[ok, 2].astype(np.float64)
        n = self.n_points.size
        self.n_points += np.bincount(flat[ok], minlength=n)
        self.z_sum += np.bincount(flat[ok], weights=z, minlength=n)
        self.z_sq += np.bincount(flat[ok], weights=z * z, minlength=n)
        return int(ok.sum())

    def add_lidar_heights(self, points_lidar: np.ndarray, calibration: Any, world_from_vehicle: np.ndarray) -> int:
        """Every point of a scan ``(N, 3+)`` (LiDAR frame) into the height statistics."""
        lfv = np.eye(4) if calibration.lidar_from_vehicle is None else np.asarray(calibration.lidar_from_vehicle)
        pw = transform_points(np.asarray(world_from_vehicle) @ invert_transform(lfv), np.asarray(points_lidar)[:, :3])
        return self.add_heights(pw)

    def layers(self) -> dict[str, np.ndarray]:
        """``{name: (H, W) float32}`` in BevGrid layout (NaN = unknown); height layers only with points."""
        h, w = self.grid.shape
        lab = self.semantic.label_map()
        known = lab >= 0
        out = {"label": np.where(known, lab, np.nan).astype(np.float32),
               "confidence": np.where(known, self.semantic.confidence(), np.nan).astype(np.float32)}
        for k in range(self.n_labels):
            out[f"votes_{k}"] = self.semantic.counts[..., k].astype(np.float32)
        if self.n_points.any():
            n = self.n_points.reshape(h, w)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = self.z_sum.reshape(h, w) / n
                var = np.maximum(self.z_sq.reshape(h, w) / n - mean ** 2, 0.0)
            out["elevation"] = np.where(n > 0, mean, np.nan).astype(np.float32)
            out["elevation_variance"] = np.where(n > 0, var, np.nan).astype(np.float32)
            out["point_count"] = n.astype(np.float32)
        return out


def grid_map_message(layers: dict[str, np.ndarray], grid: BevGrid, frame_id: str = "world",
                     stamp: Optional[float] = None) -> dict[str, Any]:
    """The ``grid_map_msgs/GridMap`` fields for BevGrid-layout ``layers`` (a dict; fill a ROS message from it)."""
    gm = {k: to_grid_map_layout(v) for k, v in layers.items()}
    size_x, size_y = grid.width, grid.height
    data = [{"layout": {"dim": [{"label": "column_index", "size": size_y, "stride": size_x * size_y},
                                {"label": "row_index", "size": size_x, "stride": size_x}], "data_offset": 0},
             "data": g.ravel(order="F")} for g in gm.values()]
    return {"header": {"frame_id": frame_id, "stamp": stamp},
            "info": {"resolution": grid.cell, "length_x": size_x * grid.cell, "length_y": size_y * grid.cell,
                     "pose": {"position": [float(grid.origin[0] + size_x * grid.cell / 2),
                                           float(grid.origin[1] + size_y * grid.cell / 2), 0.0],
                              "orientation": [0.0, 0.0, 0.0, 1.0]}},
            "layers": list(gm), "basic_layers": ["label"], "data": data,
            "outer_start_index": 0, "inner_start_index": 0}


def save_layers(path: str | Path, layers: dict[str, np.ndarray], grid: BevGrid, frame_id: str = "world",
                **extra: Any) -> Path:
    """Atomically write ``layers`` (BevGrid layout in, grid_map layout on disk) with ``resolution``,
    ``length`` ``[length_x, length_y]``, ``position`` (map centre), ``origin`` (its -x/-y corner),
    ``frame_id``, ``layers`` (names in order) and any ``extra`` arrays."""
    size_x, size_y = grid.width, grid.height
    arrays = {k: to_grid_map_layout(v).astype(np.float32) for k, v in layers.items()}
    meta = {"layers": np.asarray(list(layers)), "resolution": np.float64(grid.cell), "frame_id": np.asarray(frame_id),
            "length": np.asarray([size_x * grid.cell, size_y * grid.cell]),
            "position": np.asarray([grid.origin[0] + size_x * grid.cell / 2, grid.origin[1] + size_y * grid.cell / 2]),
            "origin": np.asarray(grid.origin, np.float64), "layout": np.asarray("grid_map")}
    clash = set(arrays) & (set(meta) | set(extra))
    if clash:
        raise fail(f"layer names {sorted(clash)} clash with metadata keys", path)
    return write_npz(path, **arrays, **meta, **{k: np.asarray(v) for k, v in extra.items()})


def load_layers(path: str | Path) -> tuple[dict[str, np.ndarray], BevGrid, dict[str, Any]]:
    """``(layers in BevGrid layout, grid, metadata)`` of a file written by :func:`save_layers`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["layers"]]
            layers = {n: from_grid_map_layout(z[n]) for n in names}
            meta = {k: z[k] for k in z.files if k not in names}
    except (OSError, KeyError, ValueError) as exc:
        raise fail(f"not a layered map ({type(exc).__name__}: {exc})", path) from None
    res = float(meta["resolution"])
    lx, ly = (float(v) for v in meta["length"])
    return layers, BevGrid((lx, ly), res, tuple(meta["origin"].tolist())), meta
