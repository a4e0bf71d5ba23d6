"""``python -m offroadlib train``: train the patch encoder on one or more manifests' anchors."""
from __future__ import annotations

import argparse

import yaml

from ..errors import OffroadError

__all__ = ["add_arguments", "run", "parse_sets"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", action="append", required=True, help="manifest YAML (repeatable)")
    p.add_argument("--out", required=True, help="run folder (checkpoint.pt, model.safetensors, loss.csv, ...)")
    p.add_argument("--variant", default=None, help="start from a paper variant: base, base_DA, BG192, BG256, BG320")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TrainConfig field, e.g. --set epochs=3 --set bg_scale=null")
    p.add_argument("--split", default="train", help="frames of this split (default train)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def parse_sets(items: list[str]) -> dict:
    """``["a=1", "b=null"]`` -> ``{"a": 1, "b": None}`` (values parsed as YAML scalars)."""
    out = {}
    for it in items:
        if "=" not in it:
            raise OffroadError(f"--set expects KEY=VALUE, got '{it}'")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v) if v.strip() else None
    return out


def run(args: argparse.Namespace) -> int:
    from ..manifest import load_manifest
    from ..train import TrainConfig, train
    from ..variants import variant_config

    sets = parse_sets(args.set)
    cfg = variant_config(args.variant, **sets) if args.variant else TrainConfig.from_dict({**TrainConfig().to_dict(), **sets})
    try:
        ms = [load_manifest(p) for p in args.manifest]
        res = train(ms, cfg, args.out, resume=args.resume, split=args.split, progress=not args.no_progress)
    except TypeError as exc:  # a --set value of the wrong type reaching the config
        raise OffroadError(f"bad --set value ({exc})") from None
    log = res.log
    print(f"trained {len(res.history)} steps in {log['total_s']:.1f} s on {log['device']}: final loss "
          f"{log['final_loss']:.4f}; wrote {res.paths['model']} and {res.paths['checkpoint']}")
    return 0
