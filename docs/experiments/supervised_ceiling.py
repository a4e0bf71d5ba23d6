"""How far could any assignment of these features go? A supervised ceiling (ninth session; a probe, no choice
is made from it; validation frames only).

    PYTHONPATH=. .venv/bin/python docs/experiments/supervised_ceiling.py RUNS DATA

RUNS / DATA as for feature_limits.py. The method never sees class names: its labels only say same / different
within a frame. This probe cheats on purpose. It reads each anchor's grouped class (smooth, loose ground,
grass, vegetation, obstacle, water) from the mask at the anchor's centre, and fits a multinomial logistic
regression (scikit-learn) on the YCOR training anchors' features with those global classes. It then predicts
the validation anchors' classes and scores them with the per-frame ARI, as every recipe row is scored. If even
this supervised read-out of the features stays far below 0.70, the limit is in the features, not in K-means.

Printed for the recipe's three seed models (``ours``) and for the hand-made features of the same windows
(standardised on the training anchors): ``kmeans`` (the recipe's score), ``probe`` (supervised) per-frame ARI
and the probe's accuracy, YCOR val groups and RUGD val sequences.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from sklearn.linear_model import LogisticRegression

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.baselines import handcrafted_embed_fn
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width, train_centres
from offroadlib.evaluation.metrics import per_frame_anchor_scores
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import normalize_rows
from offroadlib.method.embed import AnchorSet, encoder_embed_fn, embed_anchors

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import print_rows  # noqa: E402


def mask_classes(s: AnchorSet, load=None) -> np.ndarray:
    """``(N,)`` the class of the mask at each anchor's centre: the manifest's grouped mask (255: ignored), or
    ``load(manifest, frame)``'s mask (e.g. a dataset's own fine classes)."""
    out = np.empty(len(s), np.int64)
    for j, f in enumerate(s.frames):
        sel = s.frame_index == j
        man = s.manifests[int(s.manifest_index[sel][0])]
        m = man.load_mask(f) if load is None else load(man, f)
        c = np.floor(s.centers[sel]).astype(np.int64)
        out[sel] = m[c[:, 1].clip(0, m.shape[0] - 1), c[:, 0].clip(0, m.shape[1] - 1)]
    return out


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    rows: dict[str, list[float]] = {}
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        hand = handcrafted_embed_fn(cfg.fg_size, cfg.bg_scale)
        for name, fn in (("ours", encoder_embed_fn(model, cfg)), ("handcrafted", hand)):
            c, tr = train_centres(fn, yc, 6, seed)  # fits the hand-made standardisation on training anchors
            if name == "handcrafted":
                fn.fg_size = int(round(cfg.fg_size))
            g = mask_classes(tr)
            ok = g != 255
            probe = LogisticRegression(max_iter=5000).fit(normalize_rows(tr.features)[ok], g[ok])
            for d, m in (("ycor", yc), ("rugd", ru)):
                s = embed_anchors(embed_at_width(fn, m.calibration.width, tw), m, "val")
                p = probe.predict(normalize_rows(s.features))
                gv = mask_classes(s)
                okv = gv != 255
                rows.setdefault(f"{name:11s} {d} val kmeans ARI", []).append(anchor_scores(s, c)["ari"])
                rows.setdefault(f"{name:11s} {d} val probe ARI", []).append(
                    per_frame_anchor_scores(s.labels, p, s.frame_index)["ari"])
                rows.setdefault(f"{name:11s} {d} val probe accuracy", []).append(float((p[okv] == gv[okv]).mean()))
        print(f"seed {seed} done", flush=True)
    print_rows(rows, 34)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
