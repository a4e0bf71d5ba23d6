"""``python -m offroadlib evaluate --model RUN --manifest M [--split test] [--json]``.

Scores a run folder (``RUN/model`` + ``RUN/clusters/centres.npz``) against the manifest's own
annotations: anchor accuracy R (the paper's Rand index), ARI and NMI per annotated frame of the
split and their means, and, where the frames have ground-truth masks, Hungarian pixel mIoU and
accuracy plus pixel ARI / NMI of the exact sliding-window segmentation. The model's clip is scaled
to the manifest's image width (:meth:`offroadlib.inference.run_model.RunModel.config_for`). The numbers
come from :mod:`offroadlib.evaluation.evaluate`, the functions the notebooks score with.
"""
from __future__ import annotations

import argparse
import json
import math

__all__ = ["add_arguments", "run", "evaluate_run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, metavar="RUN", help="run folder with model/ and clusters/centres.npz")
    p.add_argument("--manifest", required=True, help="manifest with anchors (and optionally masks)")
    p.add_argument("--split", default="test", help="test (default), val, train, or all")
    p.add_argument("--stride", type=int, default=None, help="pixel scores: block size (default 3 px per 640 px)")
    p.add_argument("--max-frames", type=int, default=None, help="pixel scores on at most this many frames")
    p.add_argument("--json", action="store_true", help="print the scores as JSON")
    p.add_argument("--out", help="also write the JSON to this file")


def evaluate_run(run, m, split: str = "test", stride=None, max_frames=None) -> dict:
    """Anchor and pixel scores of a loaded run on manifest ``m`` (see the module docstring)."""
    from ..inference.exact import exact_embed_fn
    from ..errors import fail
    from ..evaluation.evaluate import evaluate_anchors, pixel_scores
    from ..inference.run_model import default_stride
    from ..inference.segment import segment_exact

    sp = None if split == "all" else split
    if sp not in (None, "train", "val", "test"):
        raise fail(f"--split must be train, val, test or all, got '{split}'", None, None, "--split")
    width = m.calibration.width
    cfg = run.config_for(width)
    fn = exact_embed_fn(run.model, cfg)
    frames = m.frames_with_anchors(sp)
    out: dict = {"split": split, "k": run.k, "clip_px": float(cfg.fg_size), "image_width": width,
                 "train_width": run.train_width, "anchors": None, "pixels": None, "notes": []}
    if not frames:
        have = sorted({f.split or "none" for f in m.frames_with_anchors()})
        out["notes"].append(f"no annotated frame in split '{split}' (annotated splits: {have or 'none'}): "
                            "no anchor scores")
    else:
        a = evaluate_anchors(fn, run.centres, manifest=m, split=sp)
        rows = [dict(r, frame=frames[int(r["frame"])].id) for r in a["per_frame"]]  # frame index -> frame id
        out["anchors"] = {"accuracy": a["accuracy"], "ari": a["ari"], "nmi": a["nmi"], "n_frames": a["n_frames"],
                          "per_frame": rows}
        if a["n_frames"] < len(frames):
            out["notes"].append(f"{len(frames) - a['n_frames']} annotated frame(s) with fewer than 2 anchors not scored")
    pool = [f for f in m.frames if f.mask and (sp is None or f.split == sp)]
    if max_frames:
        pool = pool[:int(max_frames)]
    if not pool:
        out["notes"].append(f"no frame of split '{split}' has a ground-truth mask: no pixel scores")
    else:
        st = default_stride(width) if stride is None else int(stride)
        segs = [segment_exact(fn, m.load_image(f), run.centres, stride=st, fg_size=int(round(cfg.fg_size)), batch=4096)
                for f in pool]  # one frame at a time
        px = pixel_scores(segs, [m.load_mask(f) for f in pool], m.ignore_ids, n_pred=run.k)
        out["pixels"] = dict(px, n_frames=len(pool), stride=st)
    if out["anchors"] is None and out["pixels"] is None:
        raise fail(f"nothing to score in split '{split}': no annotated frame with 2 or more anchors and no mask",
                   m._path, None, "--split")
    return out


def _f(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4f}"


def run(args: argparse.Namespace) -> int:
    from ..io import write_json
    from ..data.manifest import load_manifest
    from ..inference.run_model import load_run

    m = load_manifest(args.manifest)
    r = evaluate_run(load_run(args.model), m, args.split, args.stride, args.max_frames)
    if args.out:
        write_json(args.out, r)
    if args.json:
        print(json.dumps(r, indent=1, default=float))
        return 0
    for n in r["notes"]:
        print(f"note: {n}")
    print(f"{args.model} on {m.path} (split {args.split}): K = {r['k']}, clip {r['clip_px']:g} px at {r['image_width']} px width")
    if r["anchors"]:
        a = r["anchors"]
        print(f"{'frame':>16} {'anchors':>7} {'R':>7} {'ARI':>7} {'NMI':>7}")
        for row in a["per_frame"]:
            print(f"{str(row['frame']):>16} {row['n']:>7} {_f(row['accuracy']):>7} {_f(row['ari']):>7} {_f(row['nmi']):>7}")
        print(f"{'mean':>16} {'':>7} {_f(a['accuracy']):>7} {_f(a['ari']):>7} {_f(a['nmi']):>7}  ({a['n_frames']} frames)")
    if r["pixels"]:
        p = r["pixels"]
        print(f"pixels ({p['n_frames']} frames with masks, stride {p['stride']}): mIoU {_f(p['miou'])}, "
              f"accuracy {_f(p['pixel_accuracy'])}, ARI {_f(p['ari'])}, NMI {_f(p['nmi'])}")
    return 0
