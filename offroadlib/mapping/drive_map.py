"""Map a segmented drive: label PNGs + calibration + poses (+ LiDAR) -> layered BEV map files.

:func:`map_drive` reads, one frame at a time, the labels that ``segment`` wrote
(:func:`offroadlib.inference.segment_drive.read_label_png`) and votes them into a
:class:`~offroadlib.mapping.grid_layers.LayeredMap`:

- ``mode="flat"``: every ``pixel_stride``-th segmented pixel's ray meets the vehicle's ground plane
  (needs ``calibration.K`` and ``camera_from_vehicle`` and a pose per frame; nothing else);
- ``mode="lidar"``: LiDAR points take the label of the pixel under them and vote at their own xy
  (terrain-aware; frames without a scan are skipped and counted).

Scans also feed the height layers in either mode. The grid covers every pose plus ``range_m``.
What the data does not allow is skipped and said in ``notes`` (no pose: only the last frame is
mapped, around the vehicle; frames without labels or scans). Outputs in ``out``: ``map.npz`` (the
layers in grid_map layout, :func:`offroadlib.mapping.grid_layers.save_layers`), ``map_labels.png``,
``map_confidence.png``, ``map.ply`` (one point per mapped cell at its mean height, or 0, in its
cluster colour), ``local_map.npz`` / ``local_map.png`` (the ego-centred map of the last frame, in
the vehicle frame) and ``map.json`` (counts, notes, settings). All written atomically.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..errors import fail

__all__ = ["MapResult", "check_mappable", "map_grid", "map_drive"]


@dataclass
class MapResult:
    paths: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    frames: int = 0
    seconds: float = 0.0


def check_mappable(m, mode: str) -> None:
    """Raise one clear error when the calibration cannot project (no K or no camera_from_vehicle)."""
    c = m.calibration
    missing = [n for n, v in (("K", c.K), ("camera_from_vehicle", c.camera_from_vehicle)) if v is None]
    if missing:
        raise fail(f"a map needs the camera calibration ({' and '.join(missing)} missing): this manifest can be "
                   "segmented but not mapped", m._path, "calibration", missing[0])
    if mode == "lidar" and not any(f.lidar for f in m.frames):
        raise fail("--mode lidar needs LiDAR scans and no frame has one (use --mode flat)", m._path, None, "frames.lidar")
    if mode not in ("flat", "lidar"):
        raise fail(f"mode must be 'flat' or 'lidar', got '{mode}'", None, None, "--mode")


def map_grid(poses: np.ndarray, range_m: float, cell: float):
    """The :class:`~offroadlib.mapping.bev.BevGrid` covering every pose ``(F, 4, 4)`` plus ``range_m`` metres."""
    from .bev import BevGrid

    lo = poses[:, :2, 3].min(0) - range_m
    hi = poses[:, :2, 3].max(0) + range_m
    return BevGrid(tuple(np.maximum(hi - lo, cell)), cell, tuple(lo))


def map_drive(m, seg_dir: str | Path, out: str | Path, mode: str = "flat", cell: float = 0.2,
              range_m: float = 30.0, pixel_stride: int = 2, local_size: float = 20.0, frame_id: str = "world",
              frames: Optional[Sequence] = None, progress: bool = True, on_frame=None) -> MapResult:
    """Build the map of the frames of ``m`` segmented in ``seg_dir`` (see the module docstring)."""
    import time

    from tqdm import tqdm

    from .grid_layers import LayeredMap, grid_map_message, save_layers
    from ..io import read_json, write_json, write_png
    from .bev import write_ply
    from ..colors import colorize
    from ..inference.segment_drive import frame_file, read_label_png

    t0 = time.perf_counter()
    check_mappable(m, mode)
    import open3d  # noqa: F401  (map.ply's writer, loaded before the frames: a broken install fails here, not
    # after the whole drive, and its ~50 MB are part of the memory from the first frame on, not a late jump)
    seg_dir, out = Path(seg_dir), Path(out)
    rec = read_json(seg_dir / "segmentation.json")
    if not isinstance(rec, dict) or not isinstance(rec.get("palette"), list) or not rec["palette"]:
        raise fail("not a segmentation record (no 'palette'): run 'segment' first", seg_dir / "segmentation.json",
                   None, "palette")
    palette = np.asarray(rec["palette"], np.uint8)
    k = len(palette)
    res = MapResult()
    frames = list(m.frames if frames is None else frames)
    have = [f for f in frames if (seg_dir / "labels" / f"{frame_file(f.id)}.png").is_file()]
    if len(have) < len(frames):
        res.notes.append(f"{len(frames) - len(have)} of {len(frames)} frames have no labels in {seg_dir} (not mapped)")
    if not have:
        raise fail("no frame of this manifest is segmented in that folder (run 'segment' on it first)", seg_dir, None,
                   "--segmentation")
    posed = [f for f in have if f.pose is not None]
    if posed:
        if len(posed) < len(have):
            res.notes.append(f"{len(have) - len(posed)} segmented frames have no pose (not mapped)")
        poses = np.stack([m.pose(f) for f in posed])
    else:
        posed, poses = [have[-1]], np.eye(4)[None]
        res.notes.append(f"no frame has a pose: only the last frame ({posed[0].id}) is mapped, around the vehicle "
                         f"(frame_id 'base_link')")
        frame_id = "base_link"
    if mode == "lidar" and not any(f.lidar for f in posed):
        raise fail("--mode lidar: none of the mapped frames has a LiDAR scan (use --mode flat)", m._path, None,
                   "frames.lidar")
    lmap = LayeredMap(map_grid(poses, range_m, cell), k)
    counts: dict[str, int] = {"frames": 0, "no_scan": 0}
    for f, pose in tqdm(list(zip(posed, poses)), unit="frame", desc="map", disable=not progress):  # one frame at a time
        labels = read_label_png(seg_dir / "labels" / f"{frame_file(f.id)}.png")
        if labels.shape != (m.calibration.height, m.calibration.width):
            raise fail(f"labels are {labels.shape[1]}x{labels.shape[0]}, the manifest's frames "
                       f"{m.calibration.width}x{m.calibration.height}", seg_dir / "labels", f"frame '{f.id}'", "labels")
        if labels.max() >= k:
            raise fail(f"label {int(labels.max())} but the palette has {k} clusters", seg_dir / "labels",
                       f"frame '{f.id}'", "labels")
        pts = m.load_lidar(f) if f.lidar else None
        if mode == "flat":
            c = lmap.semantic.add_frame_flat(labels, m.calibration, pose, stride=pixel_stride, max_range=range_m)
        elif pts is not None:
            c = lmap.semantic.add_frame_lidar(labels, pts, m.calibration, pose).counts
        else:
            c = {}
        counts["no_scan"] += pts is None
        if pts is not None:
            counts["height_points"] = counts.get("height_points", 0) + lmap.add_lidar_heights(pts, m.calibration, pose)
        for key, v in c.items():
            counts[key] = counts.get(key, 0) + int(v)
        counts["frames"] += 1
        if on_frame is not None:
            on_frame(counts["frames"])
    if counts["no_scan"]:
        res.notes.append(f"{counts['no_scan']} mapped frames have no LiDAR scan"
                         + (" (skipped in lidar mode)" if mode == "lidar" else " (no height layers from them)"))
    layers = lmap.layers()
    if "elevation" not in layers:
        res.notes.append("no LiDAR: the map has no elevation, elevation_variance or point_count layers")
    out.mkdir(parents=True, exist_ok=True)
    last = posed[-1]
    res.paths["npz"] = save_layers(out / "map.npz", layers, lmap.grid, frame_id=frame_id, frame=np.asarray(last.id),
                                   mode=np.asarray(mode))
    lab = lmap.semantic.label_map()
    white = (255, 255, 255)
    res.paths["labels_png"] = write_png(out / "map_labels.png", colorize(lab, palette, white))
    res.paths["confidence_png"] = write_png(out / "map_confidence.png",
                                            np.round(lmap.semantic.confidence() * 255).astype(np.uint8))
    voted = lab >= 0
    if voted.any():
        xy = lmap.grid.centers()[voted]
        z = layers["elevation"][voted] if "elevation" in layers else np.zeros(len(xy), np.float32)
        res.paths["ply"] = write_ply(out / "map.ply", np.c_[xy, np.nan_to_num(z)], lab[voted], palette)
    else:
        res.notes.append("no vote landed in the grid: map.ply not written")
    llab, lconf, ego = lmap.semantic.crop_ego(poses[-1], (local_size, local_size), cell)
    local = {"label": np.where(llab >= 0, llab, np.nan).astype(np.float32),
             "confidence": np.where(llab >= 0, lconf, np.nan).astype(np.float32)}
    res.paths["local_npz"] = save_layers(out / "local_map.npz", local, ego, frame_id="base_link", frame=np.asarray(last.id))
    res.paths["local_png"] = write_png(out / "local_map.png", colorize(llab, palette, white))
    msg = grid_map_message(layers, lmap.grid, frame_id)
    res.frames, res.counts, res.seconds = counts["frames"], counts, time.perf_counter() - t0
    res.paths["json"] = write_json(out / "map.json", {
        "mode": mode, "cell_m": cell, "range_m": range_m, "frame_id": frame_id, "frames": res.frames,
        "last_frame": last.id, "counts": counts, "notes": res.notes, "layers": msg["layers"], "info": msg["info"],
        "grid_shape": list(lmap.grid.shape), "seconds": res.seconds})
    return res
