"""Where the default's anchor ARI is lost: the frame network alone (lite0), global centres against per-frame probes.

    PYTHONPATH=. .venv/bin/python docs/experiments/lite_limits.py RUNS PREFIX DATA [--seeds 0 1 2]

RUNS/PREFIX_s<seed>/model are the default's seed models (e.g. ``runs/lite0/runs ycor_frame_backbone-lite0``), DATA a
prepared ``real_recipe.py`` data folder. No training, no choice: a probe, read on validation only. For YCOR's
validation groups and RUGD's 12 frames outside its test split (``rugd12``), with the library's embedding of the model:

- ``global``: the scored figure (K-means, K = 6, on the YCOR training anchors; mean per-frame ARI);
- ``oracle``: K-means on each frame's own anchors, K = that frame's number of labels (uses the labels' count);
- ``oracle6``: the same with K = 6 in every frame (no label count: what per-frame clustering alone could give);
- ``adapted``: the global centres moved towards each frame's own 32 x 17 grid of points (no labels), 3 Lloyd steps
  with a prior of ``lam`` samples at the training centres (feature_limits.py's probe, now for the network).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np
from sklearn.cluster import KMeans

from feature_limits import adapted, per_frame, print_rows
from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import embed_anchors, encoder_embed_fn


def per_frame_kmeans(s, k_of) -> float:
    out = np.zeros_like(s.labels)
    for j in np.unique(s.frame_index):  # one K-means per frame
        m = s.frame_index == j
        k = min(k_of(s.labels[m]), int(m.sum()))
        out[m] = KMeans(k, n_init=10, random_state=0).fit_predict(normalize_rows(s.features[m])) if k > 1 else 0
    return per_frame(s, out)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs")
    p.add_argument("prefix")
    p.add_argument("data")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    a = p.parse_args()
    yc = load_manifest(f"{a.data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{a.data}/grouped/rugd/manifest.yaml")
    r12 = [f for f in ru.frames if f.split in ("train", "val") and f.anchors]
    rows: dict[str, list[float]] = {}
    for seed in a.seeds:
        model, cfg = load_model(f"{a.runs}/{a.prefix}_s{seed}/model")
        fn = encoder_embed_fn(model, cfg)
        c0 = fit_centres(embed_anchors(fn, yc, "train").features, 6, seed)
        for dn, m, frames in (("ycor val", yc, None), ("rugd12", ru, r12)):
            f = embed_at_width(fn, m.calibration.width, yc.calibration.width)
            s = embed_anchors(f, m, "val" if frames is None else None, frames=frames)
            rows.setdefault(f"{dn} global", []).append(anchor_scores(s, c0)["ari"])
            rows.setdefault(f"{dn} oracle", []).append(per_frame_kmeans(s, lambda lab: len(np.unique(lab))))
            rows.setdefault(f"{dn} oracle6", []).append(per_frame_kmeans(s, lambda lab: 6))
            for lam, ari in adapted(f, m, s, c0).items():
                rows.setdefault(f"{dn} adapted lam={lam}", []).append(ari)
        print(f"seed {seed} done", flush=True)
    print_rows(rows, 28)
    return 0


if __name__ == "__main__":
    sys.exit(main())
