"""``python -m offroadlib import rugd|rellis3d|orfd|ycor|folder --root DIR --out MANIFEST``.

``import ycor`` splits by near-duplicate group (the ``group`` column of ``split.csv``): ``--val-fraction`` /
``--test-fraction`` of the groups (seeded by ``--seed``) go to val / test, the rest to train.

``--out`` ending in ``.yaml`` is the manifest path; its data folder ``<out_dir>/<stem>/`` receives
the images (hard-linked or copied) and converted files. Otherwise ``--out`` is a folder holding
``manifest.yaml``. ``--groups [TABLE]`` also writes ``<stem>_groups.yaml``: masks as traversability
groups (shipped table, or TABLE), for scoring K = 6 clusters.
``import grouped --manifest M --out G [--groups TABLE]`` groups any existing manifest (synthetic too).
``import rosbag --bag PATH --image-topic T [--cloud-topic T] [--odom-topic T | --tf FRAME]
[--camera-info-topic T] [--rate HZ] --out DIR`` reads a ROS 1 or ROS 2 bag
(:mod:`offroadlib.data.adapters.rosbag`).
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

__all__ = ["add_arguments", "run"]

KINDS = ("rugd", "rellis3d", "orfd", "ycor", "folder", "grouped", "rosbag")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", choices=KINDS, help="dataset layout")
    p.add_argument("--root", help="dataset folder (all kinds but 'grouped')")
    p.add_argument("--manifest", help="grouped: the manifest to group")
    p.add_argument("--out", required=True, help="manifest path (.yaml) or output folder")
    p.add_argument("--split", help="split CSV: a 'file' or 'sequence' column and a split column "
                                   "(train/dev -> train, test/val/holdout -> test)")
    p.add_argument("--split-column", help="split column of --split (default: split, rugd_conventional_split, recommended_use)")
    p.add_argument("--test-sequences", default="", help="comma-separated sequences held out as test (others train)")
    p.add_argument("--groups", nargs="?", const="", default=None, metavar="TABLE",
                   help="also write <out>_groups.yaml with masks mapped to groups (shipped table unless TABLE)")
    p.add_argument("--copy", action="store_true", help="copy images instead of hard-linking them (when on one file system)")
    p.add_argument("--keep-no-return", action="store_true", help="rellis3d: keep all-zero (no return) LiDAR points")
    p.add_argument("--distortion", default="rellis",
                   help="rellis3d: 'rellis' (the dataset's published plumb-bob k1 k2 p1 p2 k3), 'none', or 5 comma-separated values")
    p.add_argument("--val-fraction", type=float, default=0.2, help="ycor: share of the groups held out for validation")
    p.add_argument("--test-fraction", type=float, default=0.2, help="ycor: share of the groups held out for test")
    p.add_argument("--seed", type=int, default=0, help="ycor: seed of the group split")
    p.add_argument("--masks", help="folder: folder of masks matched by file stem (id PNGs, or colour PNGs with --colors)")
    p.add_argument("--colors", help="folder: class colour table for colour masks ('id name R G B' lines, or a CSV id,name,r,g,b)")
    p.add_argument("--dataset", default="folder", help="folder: dataset name written to the manifest")
    p.add_argument("--pattern", default="**/*", help="folder: glob below --root selecting the images")
    r = p.add_argument_group("rosbag")
    r.add_argument("--bag", help="rosbag: a ROS 1 .bag file or a ROS 2 bag folder (.db3 or .mcap)")
    r.add_argument("--image-topic", help="rosbag: sensor_msgs/Image or CompressedImage topic")
    r.add_argument("--cloud-topic", help="rosbag: sensor_msgs/PointCloud2 topic (nearest scan per frame)")
    r.add_argument("--odom-topic", help="rosbag: nav_msgs/Odometry (or PoseStamped) topic for the vehicle poses")
    r.add_argument("--tf", dest="tf_frame", metavar="FRAME", help="rosbag: vehicle poses = pose of FRAME in tf")
    r.add_argument("--camera-info-topic", help="rosbag: sensor_msgs/CameraInfo topic (K, distortion)")
    r.add_argument("--rate", type=float, help="rosbag: at most this many frames per second (default: every image)")
    p.add_argument("--bit-depth", type=int, help="rosbag, folder: the bits 16-bit images' data use (e.g. 12 for a "
                   "12-bit sensor; default 16); they are scaled to 8 bits by their top 8")


def run(args: argparse.Namespace) -> int:
    from ..data.adapters.groups import grouped_manifest, load_groups

    from ..errors import fail

    if args.kind == "grouped":
        from ..data.manifest import load_manifest

        if not args.manifest:
            raise fail("'import grouped' needs --manifest M", None, None, "--manifest")
        g = grouped_manifest(load_manifest(args.manifest), load_groups(args.groups or None), args.out)
        print(f"wrote {g.path}: {len(g.frames)} frames, classes = {len(g.classes)} groups, ignore id {g.ignore_ids[0]}")
        return 0
    if args.kind == "rosbag":
        from ..data.adapters.rosbag import import_rosbag

        for flag, v in (("--bag", args.bag), ("--image-topic", args.image_topic)):
            if not v:
                raise fail(f"'import rosbag' needs {flag}", None, None, flag)
        m, notes = import_rosbag(args.bag, args.out, args.image_topic, args.cloud_topic, args.odom_topic, args.tf_frame,
                                 args.camera_info_topic, args.rate, bit_depth=16 if args.bit_depth is None else args.bit_depth)
        c = m.calibration
        print(f"wrote {m.path}: {len(m.frames)} frames {c.width}x{c.height}, {sum(f.lidar is not None for f in m.frames)} "
              f"with a scan, {sum(f.pose is not None for f in m.frames)} with a pose; calibration: "
              + (", ".join(k for k in ("K", "distortion", "camera_from_vehicle", "lidar_from_vehicle")
                           if getattr(c, k) is not None) or "image size only"))
        for n in notes:
            print(f"note: {n}")
        return 0
    if not args.root:
        raise fail(f"'import {args.kind}' needs --root DIR", None, None, "--root")
    if args.bit_depth is not None and args.kind != "folder":
        raise fail(f"--bit-depth is for 'import folder' and 'import rosbag', not '{args.kind}'", None, None, "--bit-depth")
    notes: list[str] = []
    tests = tuple(s for s in args.test_sequences.split(",") if s)
    common = dict(split=args.split, split_column=args.split_column, test_sequences=tests, link=not args.copy)
    if args.kind == "rugd":
        from ..data.adapters.rugd import import_rugd

        m = import_rugd(args.root, args.out, **common)
    elif args.kind == "rellis3d":
        from ..data.adapters.rellis3d import import_rellis3d

        m = import_rellis3d(args.root, args.out, keep_no_return=args.keep_no_return,
                            distortion=args.distortion, **common)
    elif args.kind == "ycor":
        from ..data.adapters.ycor import import_ycor

        m = import_ycor(args.root, args.out, args.val_fraction, args.test_fraction, args.seed, link=not args.copy)
    elif args.kind == "orfd":
        from ..data.adapters.orfd import import_orfd

        m = import_orfd(args.root, args.out, **common)
    else:
        from ..data.adapters.folder import import_folder

        m = import_folder(args.root, args.out, masks=args.masks, dataset=args.dataset, pattern=args.pattern,
                          colors=args.colors, bit_depth=args.bit_depth, notes=notes, **common)
    splits = Counter(f.split or "-" for f in m.frames)
    seqs = sorted({f.sequence for f in m.frames if f.sequence})
    print(f"wrote {m.path}: {len(m.frames)} frames ({', '.join(f'{k} {v}' for k, v in sorted(splits.items()))}), "
          f"{len(seqs)} sequences, {len(m.classes or [])} classes, {sum(f.mask is not None for f in m.frames)} masks")
    for n in notes:
        print(f"note: {n}")
    if args.groups is not None:
        table = load_groups(args.groups or None)
        out = m.path.with_name(m.path.stem + "_groups.yaml")
        g = grouped_manifest(m, table, out)
        print(f"wrote {g.path}: classes = {len(g.classes)} groups ({', '.join(c.name for c in g.classes)}), "
              f"ignore id {table.ignore_id}")
    return 0
