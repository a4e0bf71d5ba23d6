"""Centres that respect the annotations: K-means on the training anchors with the labels' same / different
(ninth session; validation only, no training: the recipe rows' seed models are reused).

    PYTHONPATH=. .venv/bin/python docs/experiments/constrained_centres.py RUNS DATA

RUNS / DATA as for feature_limits.py. The recipe fits its K = 6 centres by K-means on the training anchors'
features and ignores their labels; but the labels say, within each training frame, which anchors are the same
terrain (must-link) and which are different (cannot-link). Two ways to use that, each fitted on the YCOR
training anchors only and scored as every recipe row is (argmax cosine, per-frame ARI on the YCOR validation
groups and the RUGD validation sequences):

- ``must``: all anchors of one (frame, label) group take one centre: spherical K-means on the groups' summed
  unit features (a group of n anchors weighs n);
- ``must+cannot``: the same, and the groups of one frame take distinct centres: the assignment step is a
  Hungarian matching per frame (scipy's linear_sum_assignment) of its groups to the K centres, maximising
  the summed cosine (a frame with more groups than K gives the rest their best centre).

Declared before any row was read: the recipe's rule (mean of the two validation ARIs at least 0.02 above the
recipe's K-means, and every seed's mean above every one of its seeds'); of the two, the higher mean if both pass.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.cluster import kmeans_plusplus

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from recipe_table import verdict  # noqa: E402


def constrained_centres(z: np.ndarray, labels: np.ndarray, frame_index: np.ndarray, k: int, seed: int,
                        cannot: bool, n_init: int = 10, iters: int = 100) -> np.ndarray:
    """``(K, D)`` unit centres of unit rows ``z (N, D)``; one centre per (frame, label) group, and with
    ``cannot`` distinct centres for the groups of one frame. Best of ``n_init`` k-means++ starts."""
    key = np.stack([frame_index, labels], 1)
    _, g = np.unique(key, axis=0, return_inverse=True)
    g = g.ravel()
    s = np.zeros((g.max() + 1, z.shape[1]), np.float64)
    np.add.at(s, g, z)  # summed unit features per group (G, D)
    w = np.bincount(g).astype(np.float64)
    gf = np.zeros(len(w), np.int64)
    gf[g] = frame_index
    frames = [np.flatnonzero(gf == f) for f in np.unique(gf)]
    rng = np.random.default_rng(seed)
    best, best_cost = None, np.inf
    for r in range(n_init):
        c, _ = kmeans_plusplus(normalize_rows(s), k, sample_weight=w, random_state=int(rng.integers(2**31)))
        a = None
        for _ in range(iters):
            sim = s @ c.T  # (G, K): summed cosine of each group to each centre
            new = np.argmax(sim, 1)
            if cannot:
                for idx in frames:  # one small matching per frame (its groups x K centres)
                    rows, cols = linear_sum_assignment(-sim[idx])
                    new[idx[rows]] = cols
            if a is not None and np.array_equal(new, a):
                break
            a = new
            acc = np.zeros_like(c, dtype=np.float64)
            np.add.at(acc, a, s)
            empty = np.flatnonzero(np.linalg.norm(acc, axis=1) == 0)
            acc[empty] = c[empty]  # an empty centre stays where it was
            c = normalize_rows(acc)
        cost = float(w.sum() - (s * c[a]).sum())
        if cost < best_cost:
            best, best_cost = c, cost
    return best


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    res: dict[str, list[list[float]]] = {"kmeans": [], "must": [], "must+cannot": []}
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        fn = encoder_embed_fn(model, cfg)
        tr = embed_anchors(fn, yc, "train")
        z = normalize_rows(tr.features)
        cs = {"kmeans": fit_centres(tr.features, 6, seed),
              "must": constrained_centres(z, tr.labels, tr.frame_index, 6, seed, cannot=False),
              "must+cannot": constrained_centres(z, tr.labels, tr.frame_index, 6, seed, cannot=True)}
        ev = {d: embed_anchors(embed_at_width(fn, m.calibration.width, tw), m, "val") for d, m in (("ycor", yc), ("rugd", ru))}
        for name, c in cs.items():
            sc = [anchor_scores(ev[d], c)["ari"] for d in ("ycor", "rugd")]
            tr_ari = anchor_scores(tr, c)["ari"]
            res[name].append(sc)
            print(json.dumps({"seed": seed, "centres": name, "ycor_train_ari": tr_ari, "ycor_val_ari": sc[0],
                              "rugd_val_ari": sc[1]}), flush=True)
    base = list(np.asarray(res["kmeans"]).mean(1))
    for name, v in res.items():
        v = np.asarray(v)
        m = v.mean(1)
        print(f"{name:12s} YCOR {v[:, 0].mean():.3f} [{v[:, 0].min():.3f}, {v[:, 0].max():.3f}]  RUGD {v[:, 1].mean():.3f} "
              f"[{v[:, 1].min():.3f}, {v[:, 1].max():.3f}]  mean {m.mean():.3f} [{m.min():.3f}, {m.max():.3f}]  "
              f"{verdict(list(m), base) if name != 'kmeans' else '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
