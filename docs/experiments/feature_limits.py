"""What limits the real recipe's anchor ARI: three probes on the trained seed models (no training).

    PYTHONPATH=. .venv/bin/python docs/experiments/feature_limits.py RUNS DATA

RUNS holds the recipe rows' models (RUNS/ycor_default_s<seed>/model, from
`real_recipe.py row --data ycor --split val --seeds 0 1 2 --out OUT`: RUNS = OUT/runs, DATA = OUT/data).
For each seed, on the YCOR training anchors and the YCOR / RUGD validation anchors (RUGD windows scaled to
its width, as the scores are):

- ``global``: the recipe's score (K-means, K = 6, on the training anchors; mean per-frame ARI);
- ``oracle``: K-means on each frame's own anchors with K = the number of labels in that frame (the best any
  clustering of these features could do per frame; it uses the labels' count, so it is a probe only);
- ``adapted``: the centres moved towards each validation frame's own windows (a grid of 32 x 17 windows, no
  labels) by a few Lloyd steps with a prior of ``lam`` samples at the training centres.
The random-init encoder's global and oracle scores on the same anchors are printed beside them.
"""
from __future__ import annotations

import sys

import numpy as np
from sklearn.cluster import KMeans

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.baselines import random_encoder
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.evaluation.metrics import per_frame_anchor_scores
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import embed_anchors, encoder_embed_fn


def per_frame(s, clusters) -> float:
    return per_frame_anchor_scores(s.labels, clusters, s.frame_index)["ari"]


def oracle(s) -> float:
    out = np.zeros_like(s.labels)
    for j in np.unique(s.frame_index):  # one K-means per frame
        m = s.frame_index == j
        k = len(np.unique(s.labels[m]))
        out[m] = KMeans(k, n_init=10, random_state=0).fit_predict(normalize_rows(s.features[m])) if k > 1 else 0
    return per_frame(s, out)


def adapt(c0: np.ndarray, z: np.ndarray, lam: float, iters: int) -> np.ndarray:
    c = c0.copy()
    for _ in range(iters):  # Lloyd steps with a prior of lam samples at the training centres
        a = np.argmax(z @ c.T, 1)
        acc = np.zeros_like(c)
        np.add.at(acc, a, z)
        c = normalize_rows(lam * c0 + acc)
    return c


def adapted(f, m, s, c0: np.ndarray, lams=(5, 20, 200)) -> dict[int, float]:
    """Per prior ``lam``: the per-frame ARI of anchors ``s`` when ``c0`` is adapted to each frame's own 32 x 17 grid
    of points embedded by ``f`` (no labels; 3 Lloyd steps, :func:`adapt`)."""
    w, h = m.calibration.image_size
    xs, ys = np.arange(w / 64, w, w / 32), np.arange(w / 64, h, w / 32)
    grid = np.stack([g.ravel() for g in np.meshgrid(xs, ys)], 1).astype(np.float32)
    dense = [normalize_rows(np.asarray(f(m.load_image(fr), grid), np.float32)) for fr in s.frames]
    z = normalize_rows(s.features)
    out = {}
    for lam in lams:
        cl = np.empty(len(z), np.int64)
        for j in range(len(s.frames)):  # one adaptation per frame
            sel = s.frame_index == j
            cl[sel] = np.argmax(z[sel] @ adapt(c0, dense[j], lam, 3).T, 1)
        out[lam] = per_frame(s, cl)
    return out


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    rows: dict[str, list[float]] = {}
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        for name, mdl in (("recipe", model), ("random_init", random_encoder(cfg, seed))):
            fn = encoder_embed_fn(mdl, cfg)
            tr = embed_anchors(fn, yc, "train")
            c0 = fit_centres(tr.features, 6, seed)
            rows.setdefault(f"{name} ycor train global", []).append(anchor_scores(tr, c0)["ari"])
            rows.setdefault(f"{name} ycor train oracle", []).append(oracle(tr))
            for dn, m in (("ycor", yc), ("rugd", ru)):
                f = embed_at_width(fn, m.calibration.width, yc.calibration.width)
                s = embed_anchors(f, m, "val")
                rows.setdefault(f"{name} {dn} val global", []).append(anchor_scores(s, c0)["ari"])
                rows.setdefault(f"{name} {dn} val oracle", []).append(oracle(s))
                if name != "recipe":
                    continue
                for lam, ari in adapted(f, m, s, c0).items():
                    rows.setdefault(f"{name} {dn} val adapted lam={lam}", []).append(ari)
        print(f"seed {seed} done", flush=True)
    print_rows(rows, 36)
    return 0


def print_rows(rows: dict[str, list[float]], width: int) -> None:
    """One line per probe: its name, the mean and [min, max] over seeds."""
    for k, v in rows.items():
        print(f"{k:{width}s} {np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]")


def val_aris(fn, centres: np.ndarray, yc, ru) -> dict[str, float]:
    """YCOR and RUGD validation ARI of ``fn`` against ``centres`` (argmax cosine; RUGD windows scaled to its width)."""
    return {dn: anchor_scores(embed_anchors(embed_at_width(fn, m.calibration.width, yc.calibration.width), m, "val"),
                              centres)["ari"] for dn, m in (("ycor", yc), ("rugd", ru))}


def add_row(rows: dict, means: dict, name: str, sc: dict[str, float], what: str) -> None:
    """Record (and print, as ``what``) one seed of row ``name``: its two validation ARIs and their mean."""
    print(f"{what}: ycor {sc['ycor']:.3f} rugd {sc['rugd']:.3f}", flush=True)
    rows.setdefault(f"{name} ycor val", []).append(sc["ycor"])
    rows.setdefault(f"{name} rugd val", []).append(sc["rugd"])
    means.setdefault(name, []).append((sc["ycor"] + sc["rugd"]) / 2)


def print_verdicts(rows: dict, means: dict, base: str, width: int, name_width: int) -> None:
    """The rows' lines, then each row's mean [min, max] and the recipe rule's verdict against row ``base``."""
    from recipe_table import verdict

    print_rows(rows, width)
    for name, v in means.items():
        rule = verdict(v, means[base])
        print(f"{name:{name_width}s} mean {np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]  rule: {rule}")


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
