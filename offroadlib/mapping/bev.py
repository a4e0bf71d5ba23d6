"""Bird's-eye-view semantic map: per-cell label votes accumulated over frames (paper Sec. III-D).

A :class:`BevGrid` is a regular grid in the world frame with the manifest's ``ground_truth_map``
convention: cell ``(row, col)`` covers ``origin + (col, row) * cell`` to ``+ cell``; rows grow
with world y, columns with world x (so a saved PNG has +y pointing *down* the image, like the
ground-truth PNG). A :class:`SemanticMap` keeps integer votes ``counts[row, col, label]``
(the paper's sigma); ``label = argmax``, ``confidence = max / sum``, cells without votes are
unknown (-1, confidence 0). Votes come from

- :meth:`SemanticMap.add_frame_flat`: pixel rays cut the vehicle-frame ground plane ``z = ground_z``;
- :meth:`SemanticMap.add_frame_lidar`: terrain-aware, LiDAR points take the label of the pixel under
  them (:func:`offroadlib.mapping.lidar.transfer_labels`) and vote at their own xy;
- :meth:`SemanticMap.add_frame_depth`: terrain-aware through a per-pixel depth image;

each mapped into the world through ``world_from_vehicle``. Accumulation is one ``np.bincount``.
A map is scored against a ground-truth map by :func:`offroadlib.mapping.scores.score_map`.

Examples:
    >>> import numpy as np
    >>> m = SemanticMap(BevGrid(extent=(4, 4), cell=1.0), n_labels=3)
    >>> m.add_points(np.array([[0.5, 0.5], [0.6, 0.4], [0.5, 0.5], [9.0, 9.0]]), np.array([2, 2, 1, 0]))["accumulated"]
    3
    >>> int(m.label_map()[2, 2]), round(float(m.confidence()[2, 2]), 3), int(m.label_map()[0, 0])
    (2, 0.667, -1)
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ..checks import check_shape
from .geometry import CameraModel, backproject_depth, backproject_ground, camera_model, pixel_grid
from ..data.transforms import invert_transform, transform_points
from ..errors import fail
from ..io import atomic_path, write_npz, write_png
from .lidar import LabelTransfer, segmentation_arrays, transfer_labels

__all__ = ["BevGrid", "SemanticMap", "write_ply"]


class BevGrid:
    """Regular world grid: ``extent = (x_size, y_size)`` metres, ``cell`` metres, ``origin = (x0, y0)`` of
    the corner of cell (0, 0) (default: centred on the world origin). ``shape = (H, W)``."""

    def __init__(self, extent: Sequence[float] = (40.0, 40.0), cell: float = 0.2,
                 origin: Optional[Sequence[float]] = None) -> None:
        ex, ey = (float(v) for v in extent)
        if cell <= 0 or ex <= 0 or ey <= 0:
            raise ValueError(f"need cell > 0 and a positive extent, got cell={cell}, extent={tuple(extent)}")
        self.cell = float(cell)
        self.width, self.height = int(round(ex / cell)), int(round(ey / cell))
        if self.width < 1 or self.height < 1:
            raise ValueError(f"extent {tuple(extent)} holds no {cell} m cell")
        self.origin = np.array([-ex / 2, -ey / 2] if origin is None else origin, dtype=np.float64)
        check_shape(self.origin, (2,), "origin")

    @classmethod
    def centered(cls, center_xy: Sequence[float], extent: Sequence[float] = (40.0, 40.0), cell: float = 0.2) -> "BevGrid":
        """A grid of ``extent`` centred on world point ``center_xy``."""
        return cls(extent, cell, (center_xy[0] - extent[0] / 2, center_xy[1] - extent[1] / 2))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def index(self, xy: Any) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell index ``(N,)`` int64 (``row * W + col``) of world points ``(N, 2+)`` and an in-grid mask ``(N,)``."""
        xy = np.asarray(xy)
        if xy.ndim != 2 or xy.shape[1] < 2:
            raise ValueError(f"xy: expected shape (N, 2+), got {xy.shape}")
        inv = 1.0 / self.cell
        col = np.floor((xy[:, 0] - self.origin[0]) * inv)
        row = np.floor((xy[:, 1] - self.origin[1]) * inv)
        with np.errstate(invalid="ignore"):
            ok = (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        flat = np.where(ok, row * self.width + col, 0).astype(np.int64)
        return flat, ok

    def centers(self) -> np.ndarray:
        """World xy of every cell centre ``(H, W, 2)``."""
        r, c = np.mgrid[0:self.height, 0:self.width]
        return np.stack([self.origin[0] + (c + 0.5) * self.cell, self.origin[1] + (r + 0.5) * self.cell], axis=-1)


class SemanticMap:
    """Vote counts ``counts (H, W, n_labels)`` int64 over a :class:`BevGrid`.

    Args:
        grid: the grid; n_labels: number of labels (ids ``0..n_labels-1``; -1 is ignored);
        keep_points: keep every voting point (world xyz, label) for :meth:`to_ply`.
    """

    def __init__(self, grid: BevGrid, n_labels: int, keep_points: bool = False) -> None:
        if n_labels < 1:
            raise ValueError(f"n_labels must be >= 1, got {n_labels}")
        self.grid, self.n_labels, self.keep_points = grid, int(n_labels), keep_points
        self.counts = np.zeros((grid.height, grid.width, self.n_labels), np.int64)
        self._points: list[np.ndarray] = []
        self._labels: list[np.ndarray] = []

    # --- accumulation ------------------------------------------------------------------------------
    def add_points(self, xy_world: Any, labels: Any) -> dict:
        """Add one vote per point ``xy_world (N, 2+)`` with ``labels (N,)`` (-1 ignored).

        Returns:
            counts ``n_in = unlabelled + outside_grid + accumulated``.

        Raises:
            ValueError: shapes disagree or a label is ``>= n_labels`` / ``< -1``.
        """
        lab = np.asarray(labels)
        xy = np.asarray(xy_world)
        if xy.ndim != 2 or xy.shape[1] < 2:
            raise ValueError(f"xy_world: expected shape (N, 2+), got {xy.shape}")
        check_shape(lab, (xy.shape[0],), "labels")
        if not np.issubdtype(lab.dtype, np.integer):
            raise ValueError(f"labels must be integers, got dtype {lab.dtype}")
        if lab.size and (lab.max() >= self.n_labels or lab.min() < -1):
            raise ValueError(f"labels must be in -1..{self.n_labels - 1}, got {lab.min()}..{lab.max()}")
        g = self.grid
        ft = xy.dtype if xy.dtype in (np.float32, np.float64) else np.float64
        with np.errstate(invalid="ignore"):   # NaN coordinates fail every comparison: outside
            col = (xy[:, 0] - ft.type(g.origin[0])) * ft.type(1.0 / g.cell)
            row = (xy[:, 1] - ft.type(g.origin[1])) * ft.type(1.0 / g.cell)
            ok = (col >= 0) & (col < g.width) & (row >= 0) & (row < g.height)
            # truncation equals floor here: negative values are already outside
            key = (row.astype(np.intp) * g.width + col.astype(np.intp)) * self.n_labels + lab
        labelled = lab >= 0
        use = ok & labelled
        size = self.counts.size
        key[~use] = size                                        # one spill bin, dropped below
        self.counts += np.bincount(key, minlength=size + 1)[:size].reshape(self.counts.shape)
        if self.keep_points:
            p = np.asarray(xy_world, dtype=np.float64)
            p = p if p.shape[1] >= 3 else np.c_[p, np.zeros(len(p))]
            self._points.append(p[use, :3])
            self._labels.append(lab[use].astype(np.int64))
        n = int(xy.shape[0])
        return {"n_in": n, "unlabelled": int((~labelled).sum()), "outside_grid": int((labelled & ~ok).sum()),
                "accumulated": int(use.sum())}

    def add_frame_flat(self, seg: Any, calibration: Any, world_from_vehicle: Any, stride: int = 1,
                       ground_z: float = 0.0, max_range: float = np.inf, plane: str = "vehicle") -> dict:
        """Flat-ground mode: every ``stride``-th segmented pixel votes where its ray meets the plane
        ``z = ground_z`` of the vehicle frame (``plane="vehicle"``) or of the world (``plane="world"``).
        Returns counts: ``pixels`` (segmented, sampled), ``no_ground`` (at or above the horizon, or beyond
        ``max_range``) and :meth:`add_points`'s counts of the rest."""
        cam = camera_model(calibration)
        if plane not in ("vehicle", "world"):
            raise ValueError(f"plane must be 'vehicle' or 'world', got {plane!r}")
        labels, _, valid = segmentation_arrays(seg, (cam.height, cam.width))
        uv = pixel_grid(cam.width, cam.height, stride)
        ui, vi = uv[:, 0].astype(np.int64), uv[:, 1].astype(np.int64)
        sel = valid[vi, ui]
        uv, lab = uv[sel], labels[vi[sel], ui[sel]]
        wfv = np.asarray(world_from_vehicle, dtype=np.float64)
        if plane == "vehicle":
            xyz, hit = backproject_ground(uv, cam, ground_z=ground_z, max_range=max_range)
            w = transform_points(wfv, xyz[hit])
        else:
            xyz, hit = backproject_ground(uv, cam, ground_z=ground_z, max_range=max_range,
                                          target_from_camera=wfv @ cam.vehicle_from_camera)
            w = xyz[hit]
        out = {"pixels": int(sel.sum()), "no_ground": int((~hit).sum())}
        out.update(self.add_points(w, lab[hit]))
        return out

    def add_frame_lidar(self, seg: Any, points_lidar: Any, calibration: Any, world_from_vehicle: Any,
                        min_depth: float = 0.1) -> LabelTransfer:
        """Terrain-aware mode: LiDAR points ``(N, 3+)`` take the pixel labels and vote at their own world xy.
        Returns the :class:`~offroadlib.mapping.lidar.LabelTransfer` with ``points_world`` / ``labels_world`` set and
        ``counts`` extended with ``outside_grid`` and ``accumulated`` (``labelled = outside_grid + accumulated``)."""
        cam = camera_model(calibration)
        tr = transfer_labels(points_lidar, seg, cam, min_depth=min_depth)
        lfv = np.eye(4) if cam.lidar_from_vehicle is None else cam.lidar_from_vehicle
        m = tr.labelled
        pw = transform_points(np.asarray(world_from_vehicle) @ invert_transform(lfv), np.asarray(points_lidar)[m, :3])
        c = self.add_points(pw, tr.labels[m])
        tr.counts.update(outside_grid=c["outside_grid"], accumulated=c["accumulated"])
        tr.points_world, tr.labels_world = pw, tr.labels[m]
        return tr

    def add_frame_depth(self, seg: Any, depth: Any, calibration: Any, world_from_vehicle: Any, kind: str = "z",
                        stride: int = 1, max_depth: float = np.inf) -> dict:
        """Terrain-aware mode through a depth image ``(H, W)`` metres: segmented pixels with depth vote at
        their back-projected world xy. Returns counts ``pixels`` (with depth) and :meth:`add_points`'s."""
        cam = camera_model(calibration)
        labels, _, valid = segmentation_arrays(seg, (cam.height, cam.width))
        pts, uv = backproject_depth(depth, cam, kind=kind, stride=stride, max_depth=max_depth)
        lab = np.where(valid[uv[:, 1], uv[:, 0]], labels[uv[:, 1], uv[:, 0]], -1)
        out = {"pixels": int(len(uv))}
        out.update(self.add_points(transform_points(world_from_vehicle, pts), lab))
        return out

    # --- read-out ---------------------------------------------------------------------------------
    def label_map(self) -> np.ndarray:
        """``(H, W)`` int64 argmax label, -1 where no votes (ties go to the lower id)."""
        return np.where(self.counts.sum(-1) > 0, self.counts.argmax(-1), -1)

    def confidence(self) -> np.ndarray:
        """``(H, W)`` float32 ``max / sum`` of the votes, 0 where no votes (never NaN)."""
        total = self.counts.sum(-1)
        return (self.counts.max(-1) / np.maximum(total, 1)).astype(np.float32)

    def lookup(self, xy_world: Any) -> tuple[np.ndarray, np.ndarray]:
        """Label ``(N,)`` (-1 unknown or outside) and confidence ``(N,)`` (0 there) of world points ``(N, 2+)``."""
        flat, ok = self.grid.index(xy_world)
        lab = np.where(ok, self.label_map().ravel()[flat], -1)
        conf = np.where(ok, self.confidence().ravel()[flat], 0.0).astype(np.float32)
        return lab, conf

    def crop_ego(self, world_from_vehicle: Any, size: Sequence[float] = (20.0, 20.0), cell: Optional[float] = None
                 ) -> tuple[np.ndarray, np.ndarray, BevGrid]:
        """Ego-centred crop: labels ``(h, w)`` and confidence ``(h, w)`` on a grid in the *vehicle* frame
        (centred on the vehicle, rows along vehicle y, columns along x, nearest-cell resampling), and that grid."""
        ego = BevGrid(size, cell or self.grid.cell)
        c = ego.centers().reshape(-1, 2)
        w = transform_points(world_from_vehicle, np.c_[c, np.zeros(len(c))])
        lab, conf = self.lookup(w)
        return lab.reshape(ego.shape), conf.reshape(ego.shape), ego

    def confidence_in_camera(self, calibration: Any, world_from_vehicle: Any, depth: Any = None,
                             ground_z: float = 0.0, kind: str = "z") -> tuple[np.ndarray, np.ndarray]:
        """The map's confidence seen from the camera (paper Fig. 10f): each pixel's ground point (flat plane
        ``z = ground_z``, or ``depth (H, W)`` when given) looks up its cell. Returns confidence ``(H, W)``
        float32 (0 where unknown) and known ``(H, W)`` bool (the pixel hits a voted cell)."""
        cam = camera_model(calibration)
        if depth is None:
            uv = pixel_grid(cam.width, cam.height)
            pts, hit = backproject_ground(uv, cam, ground_z=ground_z)
            uv = uv[hit].astype(np.int64)
            pts = pts[hit]
        else:
            pts, uv = backproject_depth(depth, cam, kind=kind)
        lab, conf = self.lookup(transform_points(world_from_vehicle, pts))
        out = np.zeros((cam.height, cam.width), np.float32)
        known = np.zeros((cam.height, cam.width), bool)
        out[uv[:, 1], uv[:, 0]] = conf
        known[uv[:, 1], uv[:, 0]] = lab >= 0
        return out, known

    # --- output -----------------------------------------------------------------------------------
    def save(self, out_dir: str | Path, palette: Any = None, prefix: str = "bev", unknown=(0, 0, 0)) -> dict:
        """Write ``<prefix>_labels.png`` (colours), ``<prefix>_confidence.png`` (uint8, 255 = 1.0),
        ``<prefix>_counts.npz`` (counts, origin, cell) atomically; returns their paths."""
        out = Path(out_dir)
        pal = _palette(palette, self.n_labels)
        lab = self.label_map()
        rgb = np.where((lab >= 0)[..., None], pal[np.maximum(lab, 0)], np.asarray(unknown, np.uint8))
        paths = {"labels_png": out / f"{prefix}_labels.png", "confidence_png": out / f"{prefix}_confidence.png",
                 "counts_npz": out / f"{prefix}_counts.npz"}
        write_png(paths["labels_png"], rgb.astype(np.uint8))
        write_png(paths["confidence_png"], np.round(self.confidence() * 255).astype(np.uint8))
        write_npz(paths["counts_npz"], counts=self.counts, origin=self.grid.origin, cell=np.float64(self.grid.cell))
        return paths

    def to_ply(self, path: str | Path, palette: Any = None) -> Path:
        """Write the kept voting points (``keep_points=True``) as a coloured PLY."""
        if not self.keep_points:
            raise ValueError("this SemanticMap was made with keep_points=False: no points to write")
        pts = np.concatenate(self._points) if self._points else np.zeros((0, 3))
        lab = np.concatenate(self._labels) if self._labels else np.zeros(0, np.int64)
        if len(pts) == 0:
            raise fail("the map has no points to write (no vote landed in the grid)", path)
        return write_ply(path, pts, lab, _palette(palette, self.n_labels))


def _palette(palette: Any, n: int) -> np.ndarray:
    if palette is None:
        from ..colors import cluster_palette
        palette = cluster_palette(n)
    pal = np.asarray(palette, dtype=np.uint8)
    if pal.ndim != 2 or pal.shape[1] != 3 or pal.shape[0] < n:
        raise ValueError(f"palette: expected shape (>= {n}, 3), got {pal.shape}")
    return pal


def write_ply(path: str | Path, points: Any, labels: Any, palette: Any) -> Path:
    """Atomically write points ``(N, 3)`` coloured by ``palette[labels]`` (``(L, 3)`` uint8) as binary PLY (open3d)."""
    import open3d as o3d

    p = np.asarray(points, dtype=np.float64)
    check_shape(p, ("N", 3), "points")
    lab = np.asarray(labels, dtype=np.int64)
    check_shape(lab, (p.shape[0],), "labels")
    pal = np.asarray(palette, dtype=np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    pcd.colors = o3d.utility.Vector3dVector(pal[np.clip(lab, 0, len(pal) - 1)] / 255.0)
    with atomic_path(path) as tmp:
        if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
            raise OSError(f"open3d could not write {path}")
    return Path(path)
