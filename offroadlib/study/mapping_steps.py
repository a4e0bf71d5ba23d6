"""Notebook-shaped wiring of notebooks 05 and 06: LiDAR height statistics per cluster, BEV maps.

Built on :mod:`offroadlib.mapping.lidar`, :mod:`offroadlib.mapping.bev` and :mod:`offroadlib.mapping.geometry`; one function
per notebook step.
"""
from __future__ import annotations

import math
from typing import Any, Optional, Sequence

import numpy as np

from ..data.manifest import Manifest, load_manifest

__all__ = ["lidar_heights", "mapping_manifest", "mapping_frames", "build_maps", "map_scores", "truth_map_crop"]


def lidar_heights(m: Manifest, frames: Sequence, segs: Sequence, cell: float = 0.5) -> dict[str, Any]:
    """Label transfer image -> LiDAR on each frame, then per-cluster and per-true-class height statistics.

    Statistics are computed per frame (each scan in its own LiDAR frame, local ground per scan) and
    concatenated over frames. Returns ``clusters`` / ``classes`` ({id: stats}), the summed transfer
    ``counts``, and ``point_scores`` (Hungarian accuracy / mIoU of point clusters vs point classes).
    """
    from ..mapping.geometry import camera_model
    from ..mapping.lidar import height_stats, transfer_labels
    from ..evaluation.metrics import hungarian_scores

    cam = camera_model(m.calibration)
    per_c: dict[int, list] = {}
    per_t: dict[int, list] = {}
    counts: dict[str, int] = {}
    preds, trues = [], []
    for f, s in zip(frames, segs):  # one scan per frame
        pts = m.load_lidar(f)
        tr = transfer_labels(pts, s, cam)
        for k, v in tr.counts.items():
            counts[k] = counts.get(k, 0) + int(v)
        ok = tr.labelled
        truth = m.load_lidar_labels(f, len(pts)) if f.lidar_labels else None
        for store, lab in ((per_c, np.where(ok, tr.labels, -1)),
                           (per_t, None if truth is None else np.where(ok, truth, -1))):
            if lab is None:
                continue
            for i, st in height_stats(pts, lab, cell=cell).items():
                store.setdefault(i, []).append(st)
        if truth is not None:
            preds.append(tr.labels[ok]), trues.append(truth[ok])

    def merge(store: dict[int, list]) -> dict[int, dict[str, Any]]:
        return {i: {k: np.concatenate([s[k] for s in v]) if k in ("height", "cell_mean", "cell_var")
                    else int(sum(s[k] for s in v)) for k in v[0]} for i, v in sorted(store.items())}

    ign = [i for i in m.ignore_ids]
    if not frames:
        return {"clusters": {}, "classes": {}, "counts": {"n_in": 0, "labelled": 0},
                "point_scores": {"accuracy": math.nan, "miou": math.nan}}
    ps = hungarian_scores(np.concatenate(preds)[None], np.concatenate(trues)[None], ignore_ids=ign) if preds else {}
    return {"clusters": merge(per_c), "classes": merge(per_t), "counts": counts,
            "point_scores": {"accuracy": float(ps.get("accuracy", math.nan)), "miou": float(ps.get("miou", math.nan))}}


def mapping_manifest(m: Manifest) -> tuple[Manifest, str]:
    """The drive to map: a synthetic subset's test drive (``test/manifest.yaml`` beside ``m``, another
    world, with its own ground-truth map), else ``m`` itself. Also a one-line note."""
    p = m.root / "test" / "manifest.yaml"
    if m.dataset == "synthetic" and p.is_file():
        t = load_manifest(p)
        return t, f"mapping the new test drive {t.frames[0].sequence} (another world, never trained on)"
    return m, f"mapping {m.path.name} (its own drive)"


def mapping_frames(m: Manifest) -> tuple[list, np.ndarray, str]:
    """Frames to map and their poses ``(F, 4, 4)``: every frame with a pose; without any pose, the middle
    frame alone at the identity pose (an ego-centred single-frame map). Also a one-line note."""
    posed = [f for f in m.frames if f.pose is not None]
    if posed:
        return posed, np.stack([m.pose(f) for f in posed]), f"{len(posed)} of {len(m.frames)} frames have a pose"
    f = m.frames[len(m.frames) // 2]
    return [f], np.eye(4)[None], f"no frame has a pose: frame {f.id} alone is mapped, around the vehicle"


def build_maps(m: Manifest, frames: Sequence, segs: Sequence, n_labels: int, cell: float, margin: float,
               keep_points: bool = True, poses: Optional[np.ndarray] = None) -> dict[str, Any]:
    """Accumulate the drive into BEV maps in flat-ground and LiDAR modes (paper III-E).

    The grid covers every pose plus ``margin`` metres. ``poses`` ``(F, 4, 4)`` default to the
    manifest's. Returns ``flat`` and ``lidar`` :class:`~offroadlib.mapping.bev.SemanticMap` objects and
    per-mode vote ``counts`` (``lidar`` empty when no frame has a scan).
    """
    from ..mapping.bev import BevGrid, SemanticMap

    poses = np.stack([m.pose(f) for f in frames]) if poses is None else np.asarray(poses)
    lo, hi = poses[:, :2, 3].min(0) - margin / 2, poses[:, :2, 3].max(0) + margin / 2
    grid = BevGrid(tuple(hi - lo), cell, tuple(lo))
    maps = {"flat": SemanticMap(grid, n_labels), "lidar": SemanticMap(grid, n_labels, keep_points=keep_points)}
    counts: dict[str, dict[str, int]] = {"flat": {}, "lidar": {}}
    for f, s, pose in zip(frames, segs, poses):  # one frame at a time, as a vehicle would
        c = {"flat": maps["flat"].add_frame_flat(s, m.calibration, pose, stride=2, max_range=margin / 2)}
        if f.lidar:
            c["lidar"] = maps["lidar"].add_frame_lidar(s, m.load_lidar(f), m.calibration, pose).counts
        for mode, cc in c.items():
            for k, v in cc.items():
                counts[mode][k] = counts[mode].get(k, 0) + int(v)
    return {"flat": maps["flat"], "lidar": maps["lidar"], "counts": counts}


def map_scores(maps: dict[str, Any], m: Manifest) -> dict[str, dict[str, Any]]:
    """Score the flat and LiDAR maps against the manifest's ground-truth class map (Hungarian matching);
    NaN scores when the manifest has no ground-truth map."""
    from ..io import read_mask
    from ..mapping.scores import score_map

    if m.ground_truth_map is None:
        return {mode: {"accuracy": math.nan, "n_cells": 0, "conf_right": math.nan, "conf_wrong": math.nan}
                for mode in ("flat", "lidar")}
    gt = read_mask(m.resolve(m.ground_truth_map.path))
    return {mode: score_map(maps[mode], gt, m.ground_truth_map, mapping="hungarian", ignore_ids=m.ignore_ids)
            for mode in ("flat", "lidar")}


def truth_map_crop(m: Manifest, grid) -> np.ndarray:
    """The ground-truth class map resampled onto ``grid`` ``(H, W)`` int (-1 outside the truth)."""
    from ..io import read_mask
    from ..mapping.bev import BevGrid

    gt = read_mask(m.resolve(m.ground_truth_map.path))
    meta = m.ground_truth_map
    tg = BevGrid((gt.shape[1] * meta.resolution, gt.shape[0] * meta.resolution), meta.resolution, meta.origin)
    flat, ok = tg.index(grid.centers().reshape(-1, 2))
    return np.where(ok, gt.ravel()[np.where(ok, flat, 0)], -1).reshape(grid.shape)
