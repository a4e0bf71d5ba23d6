"""``python -m offroadlib train``: train the patch encoder on one or more manifests' anchors."""
from __future__ import annotations

import argparse

from ..errors import OffroadError
from ..overrides import parse_sets

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", action="append", required=True, help="manifest YAML (repeatable)")
    p.add_argument("--out", required=True, help="run folder (checkpoint.pt, model.safetensors, loss.csv, ...)")
    p.add_argument("--variant", default=None, help="start from a paper variant: base, base_DA, BG192, BG256, BG320")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TrainConfig field (offroadlib/config.py), e.g. --set steps=300 "
                        "--set bg_scale=null --set augment.hue=0.1")
    p.add_argument("--split", default="train", help="frames of this split (default train)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..manifest import load_manifest
    from ..config import TrainConfig
    from ..train import train
    from ..variants import variant_config

    sets = parse_sets(args.set)
    cfg = variant_config(args.variant, **sets) if args.variant else TrainConfig.from_dict(sets)
    try:
        ms = [load_manifest(p) for p in args.manifest]
        res = train(ms, cfg, args.out, resume=args.resume, split=args.split, progress=not args.no_progress)
    except TypeError as exc:  # a --set value of the wrong type reaching the config
        raise OffroadError(f"bad --set value ({exc})") from None
    log = res.log
    print(f"trained {len(res.history)} steps in {log['total_s']:.1f} s on {log['device']}: final loss "
          f"{log['final_loss']:.4f}; wrote {res.paths['model']} and {res.paths['checkpoint']}")
    return 0
