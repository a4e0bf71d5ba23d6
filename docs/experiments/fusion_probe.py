"""Does the learned embedding gain from the hand-made window statistics and the window's image row beside it?
(ninth session; validation only, no training: the recipe rows' seed models are reused.)

    PYTHONPATH=. .venv/bin/python docs/experiments/fusion_probe.py RUNS DATA

RUNS / DATA as for feature_limits.py (`real_recipe.py row --data ycor --split val --cross --no-pixels
--no-baselines --seeds 0 1 2 --out OUT`: RUNS = OUT/runs, DATA = OUT/data).

Each anchor's feature becomes ``[z, a * h, b * (2 y / H - 1)]`` (row-normalised by K-means and the
argmax-cosine assignment as every feature is): ``z`` the recipe model's unit embedding, ``h`` the unit
hand-made feature of the same windows (Lab mean / std + LBP histogram of the foreground and background
windows, standardised on the YCOR training anchors: the baseline's features), ``y / H`` the window centre's
image row as a share of the frame's height. K = 6 K-means on the YCOR training anchors, per-frame ARI on the
YCOR validation groups and the RUGD validation sequences, as every recipe row is scored.

Declared before any row was read: the grid a in {0, 0.5, 1} x b in {0, 0.5, 1} ((0, 0) is the recipe);
a setting passes the recipes' rule (mean of the two validation ARIs at least 0.02 above the recipe's, and
every seed's mean above every one of the recipe's seeds); of those that pass, the highest mean is taken.
"""
from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import numpy as np

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width, fitted_baselines
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import AnchorSet, embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from recipe_table import verdict  # noqa: E402

GRID = list(itertools.product((0.0, 0.5, 1.0), (0.0, 0.5, 1.0)))


def parts(fn, hand, m, split: str, train_width: int) -> tuple[AnchorSet, np.ndarray, np.ndarray]:
    """Anchors of ``m``'s ``split`` (learned features), their hand-made features and image rows in [-1, 1]."""
    s = embed_anchors(embed_at_width(fn, m.calibration.width, train_width), m, split)
    h = embed_anchors(embed_at_width(hand, m.calibration.width, train_width), m, split).features
    rows = 2.0 * s.centers[:, 1] / m.calibration.image_size[1] - 1.0
    return s, normalize_rows(h), rows.astype(np.float32)


def fused(s: AnchorSet, h: np.ndarray, y: np.ndarray, a: float, b: float) -> AnchorSet:
    f = np.concatenate([normalize_rows(s.features), a * h, b * y[:, None]], 1)
    return AnchorSet(f, s.labels, s.frame_ids, s.frame_index, s.centers, s.manifest_index, s.manifests, s.frames)


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    res: dict[tuple, list[list[float]]] = {g: [] for g in GRID}
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        fn = encoder_embed_fn(model, cfg)
        hand = fitted_baselines(cfg, yc, 6, seed)["handcrafted"][0]  # standardised on the training anchors only
        tr = parts(fn, hand, yc, "train", tw)
        ev = {"ycor": parts(fn, hand, yc, "val", tw), "rugd": parts(fn, hand, ru, "val", tw)}
        for a, b in GRID:
            c = fit_centres(fused(*tr, a, b).features, 6, seed)
            sc = [anchor_scores(fused(*ev[d], a, b), c)["ari"] for d in ("ycor", "rugd")]
            res[(a, b)].append(sc)
            print(json.dumps({"seed": seed, "a": a, "b": b, "ycor_val_ari": sc[0], "rugd_val_ari": sc[1]}), flush=True)
    base = list(np.asarray(res[(0.0, 0.0)]).mean(1))
    for (a, b), v in res.items():
        v = np.asarray(v)
        m = v.mean(1)
        print(f"a={a:.1f} b={b:.1f}  YCOR {v[:, 0].mean():.3f}  RUGD {v[:, 1].mean():.3f}  "
              f"mean {m.mean():.3f} [{m.min():.3f}, {m.max():.3f}]  {verdict(list(m), base) if (a, b) != (0.0, 0.0) else '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
