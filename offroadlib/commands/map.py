"""``python -m offroadlib map --manifest M --segmentation DIR --out DIR [--mode flat|lidar]``.

Builds the bird's-eye-view map of a drive that ``segment`` wrote to ``--segmentation``
(:func:`offroadlib.mapping.drive_map.map_drive`): ``map.npz`` (layers ``label``, ``confidence``,
``votes_<k>``, with LiDAR ``elevation``, ``elevation_variance``, ``point_count``; laid out as a ROS
``grid_map``, see ``docs/grid_map.md``), ``map_labels.png``, ``map_confidence.png``, ``map.ply``,
and the ego-centred ``local_map.npz`` / ``.png`` of the last frame. Flat mode needs only the
calibration (K, camera_from_vehicle) and the poses; what the data lacks is skipped and said.
"""
from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", required=True, help="manifest of the drive (calibration, poses, optional LiDAR)")
    p.add_argument("--segmentation", required=True, metavar="DIR", help="output folder of 'segment'")
    p.add_argument("--out", required=True, help="output folder for the map files")
    p.add_argument("--mode", choices=("flat", "lidar"), default="flat",
                   help="flat: pixel rays meet the ground plane; lidar: LiDAR points carry the labels")
    p.add_argument("--frames", default=None, metavar="SPEC", help="as for segment (default all)")
    p.add_argument("--cell", type=float, default=0.2, help="cell size in metres (default 0.2)")
    p.add_argument("--range", type=float, default=30.0, dest="range_m", help="metres mapped around each pose (default 30)")
    p.add_argument("--pixel-stride", type=int, default=2, help="flat mode: every n-th pixel votes (default 2)")
    p.add_argument("--local-size", type=float, default=20.0, help="side of the ego-centred local map in metres")
    p.add_argument("--frame-id", default="world", help="grid_map frame id of the world map (default world)")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from ..mapping.drive_map import map_drive
    from ..errors import fail
    from ..data.manifest import load_manifest
    from ..inference.segment_drive import select_frames

    for name, v in (("--cell", args.cell), ("--range", args.range_m), ("--local-size", args.local_size)):
        if not v > 0:
            raise fail(f"{name} must be > 0, got {v}", None, None, name)
    if args.pixel_stride < 1:
        raise fail(f"--pixel-stride must be >= 1, got {args.pixel_stride}", None, None, "--pixel-stride")
    m = load_manifest(args.manifest)
    frames = select_frames(m, args.frames)
    r = map_drive(m, args.segmentation, args.out, mode=args.mode, cell=args.cell, range_m=args.range_m,
                  pixel_stride=args.pixel_stride, local_size=args.local_size, frame_id=args.frame_id,
                  frames=frames, progress=not args.no_progress)
    for n in r.notes:
        print(f"note: {n}")
    c = r.counts
    print(f"mapped {r.frames} frame(s) in {args.mode} mode in {r.seconds:.1f} s: {c.get('accumulated', 0)} votes in the grid"
          + (f", {c['height_points']} LiDAR points in the height layers" if c.get("height_points") else ""))
    print(f"wrote {args.out}: " + ", ".join(sorted(p.name for p in r.paths.values())))
    return 0
