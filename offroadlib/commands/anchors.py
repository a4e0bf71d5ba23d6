"""``python -m offroadlib anchors simulate|import ...``: put anchors on a manifest's frames.

``simulate --manifest M --per-frame 20 --seed S [--groups [TABLE]] [--frames train|test|all] [--out M2]``
draws anchors on frames with masks with the simulated annotator
(:func:`offroadlib.data.adapters.simulate.simulate_manifest_anchors`), on class ids or, with ``--groups``, on
traversability groups. Box side: 32 px per 640 px of image width unless ``--box-size``. Each
frame's draw is seeded by ``(seed, crc32(frame id))``: the same seed gives the same anchors
whatever the frame order or selection.

``import labelme|coco|cvat|labelstudio --manifest M --input FILE_OR_DIR --out M2`` reads boxes from an
annotation tool (label text -> per-frame integer id; names in ``<M2 stem>.anchor_labels.json``).
The new manifest must lie in M's folder (paths stay relative to it); it is written atomically.
"""
from __future__ import annotations

import argparse

from ..data.adapters._anchors import check_out_path
from ..data.adapters.simulate import simulate_manifest_anchors
from ..errors import fail
from ..data.manifest import load_manifest, save_manifest

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    s = sub.add_parser("simulate", help="simulated annotator on frames with masks")
    s.add_argument("--manifest", required=True)
    s.add_argument("--per-frame", type=int, default=20, help="anchors per frame (default 20)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--groups", nargs="?", const="", default=None, metavar="TABLE",
                   help="label anchors by group (shipped table unless TABLE), not by class")
    s.add_argument("--frames", choices=("train", "test", "all"), default="all", help="which frames (default all)")
    s.add_argument("--box-size", type=int, help="box side in px (default 32 per 640 px of width)")
    s.add_argument("--purity", type=float, default=0.9, help="minimum fraction of the box in one label")
    s.add_argument("--out", help="output manifest in the same folder (default: update --manifest in place)")
    i = sub.add_parser("import", help="anchors from LabelMe JSON, COCO JSON, CVAT XML or Label Studio JSON")
    i.add_argument("format", choices=("labelme", "coco", "cvat", "labelstudio"))
    i.add_argument("--manifest", required=True)
    i.add_argument("--input", required=True, help="annotation file (LabelMe: file or folder of .json)")
    i.add_argument("--out", required=True, help="output manifest in the same folder as --manifest")
    i.add_argument("--box-size", type=int, help="side of boxes around clicks and inside polygons (default 32 per 640 px)")
    i.add_argument("--per-polygon", type=int, default=4, help="boxes placed inside each polygon (default 4)")
    i.add_argument("--purity", type=float, default=0.9, help="share of a box inside its polygon or mask (default 0.9)")
    i.add_argument("--seed", type=int, default=0, help="seed of the box placement inside polygons")


def run(args: argparse.Namespace) -> int:
    m = load_manifest(args.manifest)
    if args.action == "simulate":
        from ..data.adapters.groups import load_groups

        out = check_out_path(m, args.out or args.manifest)
        table = load_groups(args.groups or None) if args.groups is not None else None
        new, st = simulate_manifest_anchors(m, args.per_frame, args.seed, table, args.frames, args.box_size, args.purity)
        save_manifest(new, out)
        load_manifest(out)
        print(f"wrote {out}: {st.get('anchors', 0)} anchors on {st.get('frames', 0)} frames "
              f"({'groups' if table else 'classes'}; {st.get('empty', 0)} frames got none, "
              f"{st.get('single_label', 0)} a single label)")
        return 0
    from ..data.adapters._anchors import import_records

    if args.format == "labelme":
        from ..data.adapters.labelme import read_labelme_input

        recs = read_labelme_input(args.input, args.box_size)
    elif args.format == "coco":
        from ..data.adapters.coco import read_coco

        recs = read_coco(args.input)
    elif args.format == "labelstudio":
        from ..data.adapters.labelstudio import read_labelstudio

        recs = read_labelstudio(args.input, args.box_size)
    else:
        from ..data.adapters.cvat import read_cvat

        recs = read_cvat(args.input, args.box_size)
    if args.per_polygon < 1 or not 0 < args.purity <= 1:
        raise fail(f"need --per-polygon >= 1 and 0 < --purity <= 1, got {args.per_polygon}, {args.purity}",
                   None, None, "--per-polygon/--purity")
    new, summ = import_records(m, recs, args.out, box_size=args.box_size, per_polygon=args.per_polygon,
                               purity=args.purity, seed=args.seed)
    load_manifest(args.out)
    n = sum(len(f.anchors) for f in new.frames if f.anchors)
    print(f"wrote {args.out}: {summ.boxes} boxes imported, {n} anchors on {len(new.frames_with_anchors())} frames")
    for line in summ.lines():
        print(line)
    return 0
