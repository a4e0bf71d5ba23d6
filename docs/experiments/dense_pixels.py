"""Pixel scores of the window recipe and of the window + whole-frame pair on the validation frames (seventeenth
session; declared before it was run, after ``dense_fcn.py``'s confirmation was read; a report, no choice is made from
it, and no test split is read).

    PYTHONPATH=. .venv/bin/python docs/experiments/dense_pixels.py RUNS DATA MODELS [--seeds 0 1 2]
        [--log dense_pixels_17.jsonl]

RUNS / DATA as for ``dense_fcn.py --runs`` (the recipe's seed models ``RUNS/ycor_default_s<seed>/model`` and its data
folder), MODELS the ``--models`` folder where ``dense_fcn.py`` saved its ``anchors`` networks (600 steps).

Why: the issue asks for pixel scores beside the anchor ARI, and the pair passed on anchors only. Each frame is
labelled on a grid of window centres (16 px apart at 1024 px width, scaled to the frame's width), every pixel taking
its nearest grid point's cluster; the clusters are the K = 6 K-means centres of the YCOR training anchors embedded the
same way. Scores are the library's ``hungarian_scores`` (one matching of clusters to the grouped classes over all of
a dataset's validation frames; void ignored): mIoU and pixel accuracy, YCOR validation groups and RUGD validation
sequences, for ``window`` (the recipe) and ``pair`` (``dense_fcn.Pair``), seeds 0-2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from offroadlib.evaluation.evaluate import embed_at_width, scaled_stride
from offroadlib.evaluation.metrics import hungarian_scores
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import assign, fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from dense_fcn import DenseEmbed, Pair, fcn_model  # noqa: E402
from region_pooling import validation_sets  # noqa: E402

STRIDE_1024 = 16


def label_frame(fn, image: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``(H, W)`` cluster map: ``fn``'s features on a grid of centres, each pixel its nearest grid point's cluster."""
    h, w = image.shape[:2]
    s = scaled_stride(STRIDE_1024, w, 1024)
    us, vs = np.arange(s / 2, w, s), np.arange(s / 2, h, s)
    gx, gy = np.meshgrid(us, vs)
    z = fn(image, np.stack([gx.ravel(), gy.ravel()], 1).astype(np.float32))
    lab = np.asarray(assign(z.astype(np.float32), centres)[0]).reshape(len(vs), len(us))
    return lab[np.minimum(np.arange(h) // s, len(vs) - 1)][:, np.minimum(np.arange(w) // s, len(us) - 1)]


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs")
    p.add_argument("data")
    p.add_argument("models")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--log", default="dense_pixels_17.jsonl")
    a = p.parse_args()
    torch.set_num_threads(2)
    yc, ru, tw = validation_sets(a.data)
    rows = []
    with open(a.log, "a") as log:
        for seed in a.seeds:
            wm, wcfg = load_model(f"{a.runs}/ycor_default_s{seed}/model")
            dense = DenseEmbed(fcn_model("anchors", yc, seed, 600, Path(a.models))[0])  # saved by dense_fcn.py
            for method in ("window", "pair"):
                def fn_for(m):
                    win = embed_at_width(encoder_embed_fn(wm, wcfg), m.calibration.width, tw)
                    return win if method == "window" else Pair(win, dense)
                c = fit_centres(embed_anchors(fn_for(yc), yc, "train").features, 6, seed)
                rec = {"method": method, "seed": seed}
                for name, m in (("ycor", yc), ("rugd", ru)):
                    frames = [f for f in m.frames if f.split == "val" and f.mask]
                    fn = fn_for(m)
                    preds = [label_frame(fn, m.load_image(f), c) for f in frames]
                    sc = hungarian_scores(preds, [m.load_mask(f) for f in frames], ignore_ids=[255], n_pred=6,
                                          n_gt=len(m.class_table()))
                    rec[name] = {"miou": float(sc["miou"]), "accuracy": float(sc["accuracy"]), "frames": len(frames)}
                print(json.dumps(rec), flush=True)
                log.write(json.dumps(rec) + "\n")
                log.flush()
                rows.append(rec)
    for method in ("window", "pair"):
        r = [x for x in rows if x["method"] == method]
        for name in ("ycor", "rugd"):
            v = np.array([[x[name]["miou"], x[name]["accuracy"]] for x in r])
            print(f"{method} {name}: mIoU {v[:, 0].mean():.3f} [{v[:, 0].min():.3f}, {v[:, 0].max():.3f}], "
                  f"pixel accuracy {v[:, 1].mean():.3f} [{v[:, 1].min():.3f}, {v[:, 1].max():.3f}] "
                  f"({r[0][name]['frames']} frames, {len(r)} seeds)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
