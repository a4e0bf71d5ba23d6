"""Label-free projections of the embeddings before K-means, on the recipe's seed models (sixteenth session;
validation only, no training).

    PYTHONPATH=. .venv/bin/python docs/experiments/pca_rows.py RUNS DATA [--log ROWS.jsonl]
    PYTHONPATH=. .venv/bin/python docs/experiments/pca_rows.py --table ROWS.jsonl

RUNS / DATA as for region_pooling.py. A principal component analysis (scikit-learn) is fitted on the YCOR training
anchors' unit embeddings only. The training and the scored anchors are projected the same way and renormalised, and
then K = 6 centres are fitted and scored as the recipe's are.

Why: the error modes say that the features follow the light, shade and distance that drift across a frame. If that
drift is the largest variation of the embeddings, it lies along their first principal components, and removing them
(the "common direction" trick of embedding post-processing) takes it out. Whitening tests the opposite reading:
that a few large directions drown the ones that separate classes.

Rows, declared before any was read (seeds 0, 1, 2):

| row | what |
|---|---|
| none | the recipe's embedding |
| drop1 | the first principal component removed (the mean is removed too) |
| drop2 | the first two removed |
| whiten | every component scaled to unit variance (components with variance under 1e-6 of the first dropped) |

The rule is the recipe's (``recipe_table.verdict``) against ``none``. Of rows that pass, the highest mean.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import AnchorSet, embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from region_pooling import table  # noqa: E402

ROWS = ("none", "drop1", "drop2", "whiten")


def projection(row: str, train: np.ndarray):
    """``f(features (N, D)) -> (N, D')`` unit rows, fitted on ``train`` (N, D) only."""
    z = normalize_rows(train)
    if row == "none":
        return normalize_rows
    pca = PCA(random_state=0).fit(z)
    if row == "whiten":
        keep = pca.explained_variance_ > 1e-6 * pca.explained_variance_[0]
        comps, scale = pca.components_[keep], np.sqrt(pca.explained_variance_[keep])
        return lambda f: normalize_rows(((normalize_rows(f) - pca.mean_) @ comps.T) / scale)
    top = pca.components_[:int(row[-1])]  # (k, D)

    def drop(f: np.ndarray) -> np.ndarray:
        c = normalize_rows(f) - pca.mean_
        return normalize_rows(c - (c @ top.T) @ top)

    return drop


def projected(s: AnchorSet, f) -> AnchorSet:
    from dataclasses import replace

    return replace(s, features=f(s.features).astype(np.float32))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="?")
    p.add_argument("data", nargs="?")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--log", default="pca_rows_16.jsonl")
    p.add_argument("--table")
    a = p.parse_args()
    if a.table:
        return table(a.table)
    yc = load_manifest(f"{a.data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{a.data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    with open(a.log, "a") as log:
        for seed in a.seeds:
            model, cfg = load_model(f"{a.runs}/ycor_default_s{seed}/model")
            fn = encoder_embed_fn(model, cfg)
            tr = embed_anchors(fn, yc, "train")
            ev = [embed_anchors(embed_at_width(fn, m.calibration.width, tw), m, "val") for m in (yc, ru)]
            for row in ROWS:
                f = projection(row, tr.features)
                t = projected(tr, f)
                c = fit_centres(t.features, 6, seed)
                sc = [anchor_scores(projected(e, f), c)["ari"] for e in ev]
                rec = {"row": row, "seed": seed, "ycor_val_ari": sc[0], "rugd_val_ari": sc[1],
                       "ycor_train_ari": anchor_scores(t, c)["ari"]}
                print(json.dumps(rec), flush=True)
                log.write(json.dumps(rec) + "\n")
                log.flush()
    return table(a.log)


if __name__ == "__main__":
    sys.exit(main())
