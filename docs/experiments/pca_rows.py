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

import sys
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA

from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import AnchorSet, embed_anchors

sys.path.insert(0, str(Path(__file__).parent))
from region_pooling import run  # noqa: E402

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


def score_seed(a, seed: int, fn, yc, ru, tw):
    tr = embed_anchors(fn, yc, "train")
    ev = [embed_anchors(embed_at_width(fn, m.calibration.width, tw), m, "val") for m in (yc, ru)]
    for row in ROWS:
        f = projection(row, tr.features)
        t = projected(tr, f)
        c = fit_centres(t.features, 6, seed)
        sc = [anchor_scores(projected(e, f), c)["ari"] for e in ev]
        yield {"row": row, "seed": seed, "ycor_val_ari": sc[0], "rugd_val_ari": sc[1],
               "ycor_train_ari": anchor_scores(t, c)["ari"]}


def main() -> int:
    return run("pca_rows_16.jsonl", score_seed)


if __name__ == "__main__":
    sys.exit(main())
