"""``python -m offroadlib train``: train the patch encoder on one or more manifests' anchors.

``--profile real`` runs the real-frames recipe (:func:`offroadlib.method.recipe.train_recipe`, exactly what
the real profile runs): self-supervised pretraining on every train frame (labelled or not),
fine-tuning on the anchors, then K-means (``--k``) on the training anchors. It writes ``OUT/model/``
(``checkpoint.load_model``), ``OUT/clusters/centres.npz`` and ``OUT/recipe.json``; ``--set`` then takes
the recipe's vocabulary (``steps``, ``clip_1920``, ``pretrain_steps``, ... see ``profiles/real.yaml``).
"""
from __future__ import annotations

import argparse

from ..errors import OffroadError
from ..overrides import parse_sets

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manifest", action="append", required=True, help="manifest YAML (repeatable)")
    p.add_argument("--out", required=True, help="run folder (checkpoint.pt, model.safetensors, loss.csv, ...)")
    p.add_argument("--profile", default=None, help="a profile with a 'recipe' (real): pretraining + fine-tuning + centres")
    p.add_argument("--k", type=int, default=None, help="--profile: K of the centres fitted on the training anchors")
    p.add_argument("--variant", default=None, help="start from a paper variant: base, base_DA, BG192, BG256, BG320")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TrainConfig field (offroadlib/config.py), e.g. --set steps=300 "
                        "--set bg_scale=null --set augment.hue=0.1")
    p.add_argument("--split", default="train", help="frames of this split (default train)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..data.manifest import load_manifest
    from ..config import TrainConfig
    from ..method.train import train
    from ..method.variants import variant_config

    sets = parse_sets(args.set)
    if args.profile:
        return _run_recipe(args, sets)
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


def _run_recipe(args: argparse.Namespace, sets: dict) -> int:
    from ..data.manifest import load_manifest
    from ..method.recipe import recipe_from_profile, train_recipe

    if args.variant or args.resume:
        raise OffroadError("--profile cannot be combined with --variant or --resume")
    if args.k is not None:
        sets["K"] = args.k
    rec = recipe_from_profile(args.profile, sets)
    ms = [load_manifest(p) for p in args.manifest]
    run = train_recipe(ms, rec, args.out, progress=not args.no_progress)
    fl = run["frame_net"]
    what = (f"pretrained {rec.pretrain_steps} steps on {run['pretrain']['n_frames']} frames, fine-tuned "
            f"{rec.steps} steps" if run["train"]["windows_trained"]
            else "the windows untrained (frame_weight 1: not in the embedding)")
    what += f", the frame network {fl['steps']} steps ({fl['backbone']})" if fl else ""
    print(f"{what} on {run['train']['n_frames']} annotated frames in {run['seconds']:.1f} s on "
          f"{run['train']['device']}; wrote {run['paths']['model']} and {run['paths']['centres']} (K = {rec.K})")
    return 0
