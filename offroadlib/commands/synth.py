"""``python -m offroadlib synth``: generate a synthetic off-road dataset and its manifest."""
from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subset", choices=["A", "B", "C"], help="A narrow roads, B wide open, C woodland / flatland")
    p.add_argument("--recipe", help="a data_manifests/synthetic_*.yaml recipe (its values are the defaults)")
    p.add_argument("--frames", type=int, default=None, help="number of frames (default 100)")
    p.add_argument("--seed", type=int, default=None, help="world and annotation seed (default 0)")
    p.add_argument("--out", required=True, help="output folder (manifest.yaml goes there)")
    p.add_argument("--width", type=int, default=None, help="image width (default 640)")
    p.add_argument("--height", type=int, default=None, help="image height (default 360)")
    p.add_argument("--annotated-fraction", type=float, default=None, help="share of frames with train anchors (0.1)")
    p.add_argument("--test-fraction", type=float, default=None, help="share of frames with test anchors (0.1)")
    p.add_argument("--anchors", type=int, default=None, help="anchors per annotated frame (20)")
    p.add_argument("--beams", type=int, default=None, help="LiDAR beams (32)")
    p.add_argument("--azimuths", type=int, default=None, help="LiDAR azimuth steps (1024)")
    p.add_argument("--no-lidar", action="store_true", help="skip the LiDAR scans")
    p.add_argument("--no-depth", action="store_true", help="skip the per-pixel depth PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..errors import fail
    from ..data.synth import generate, generate_from_recipe

    kw = {k: v for k, v in dict(frames=args.frames, seed=args.seed, width=args.width, height=args.height,
                                 annotated_fraction=args.annotated_fraction, test_fraction=args.test_fraction,
                                 anchors_per_frame=args.anchors, beams=args.beams, azimuths=args.azimuths).items()
          if v is not None}
    if args.no_lidar:
        kw["lidar"] = False
    if args.no_depth:
        kw["depth"] = False
    kw["progress"] = not args.quiet
    t0 = time.perf_counter()
    if args.recipe:
        if args.subset:
            kw["subset"] = args.subset
        path = generate_from_recipe(args.recipe, args.out, **kw)
    else:
        if not args.subset:
            raise fail("give --subset A|B|C or --recipe FILE")
        kw.setdefault("frames", 100)
        kw.setdefault("seed", 0)
        path = generate(args.subset, out_dir=args.out, **kw)
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0
