"""Where the recipe's per-frame ARI is lost: splits or merges, which classes, how far apart (ninth session; a probe on
validation frames, no choice made from it).

    PYTHONPATH=. .venv/bin/python docs/experiments/error_modes.py RUNS DATA [YCOR_DIR]

RUNS / DATA as for feature_limits.py; YCOR_DIR the sample folder (default ../shared/data/ycor_dev) for the fine
YCOR classes under each anchor. For each seed model, K-means (K = 6) on the YCOR training anchors, then on the
validation anchors of YCOR and RUGD:

- anchor pairs of one frame that are the same class in two clusters (``split``) or two classes in one cluster
  (``merged``), and the clusters a frame uses minus the classes it has;
- for YCOR, which fine classes lie inside the groups that a frame splits, and the per-frame ARI against the fine
  classes instead of the groups;
- the distance between same-class pairs (as a share of the image height) when they share a cluster and when they
  are split.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.evaluation.metrics import per_frame_anchor_scores
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from supervised_ceiling import mask_classes  # noqa: E402

FINE = {0: "void", 1: "smooth trail", 2: "traversable grass", 3: "rough trail", 4: "puddle", 5: "obstacle",
        6: "low vegetation", 7: "high vegetation", 8: "sky"}


def pair_stats(s, cl: np.ndarray, height: int) -> dict:
    out = {"split": 0, "merged": 0, "extra": [], "dy_same": [], "dy_split": [], "dx_same": [], "dx_split": []}
    for j in np.unique(s.frame_index):  # one frame at a time (its anchor pairs)
        sel = s.frame_index == j
        lab, c, xy = s.labels[sel], cl[sel], s.centers[sel] / height
        iu = np.triu_indices(len(lab), 1)
        same_l, same_c = (lab[:, None] == lab[None])[iu], (c[:, None] == c[None])[iu]
        out["split"] += int((same_l & ~same_c).sum())
        out["merged"] += int((~same_l & same_c).sum())
        out["extra"].append(len(np.unique(c)) - len(np.unique(lab)))
        for k, axis in (("dx", 0), ("dy", 1)):
            d = np.abs(xy[:, None, axis] - xy[None, :, axis])[iu]
            out[f"{k}_same"].append(d[same_l & same_c])
            out[f"{k}_split"].append(d[same_l & ~same_c])
    return out


def main(runs: str, data: str, ycor_dir: str = "../shared/data/ycor_dev") -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        fn = encoder_embed_fn(model, cfg)
        c = fit_centres(embed_anchors(fn, yc, "train").features, 6, seed)
        for d, m in (("ycor", yc), ("rugd", ru)):
            s = embed_anchors(embed_at_width(fn, m.calibration.width, yc.calibration.width), m, "val")
            sc = anchor_scores(s, c)
            cl = sc["clusters"]
            p = pair_stats(s, cl, m.calibration.image_size[1])
            cat = {k: np.concatenate(v).mean() for k, v in p.items() if k.startswith("d")}
            print(f"seed {seed} {d}: pairs split {p['split']}, merged {p['merged']}; clusters minus classes a frame "
                  f"{np.mean(p['extra']):.2f}; same-class |dy|/H {cat['dy_same']:.3f} (one cluster) vs "
                  f"{cat['dy_split']:.3f} (split), |dx|/H {cat['dx_same']:.3f} vs {cat['dx_split']:.3f}")
            if d != "ycor":
                continue
            fine = mask_classes(s, lambda m, f: np.asarray(Image.open(Path(ycor_dir) / "masks" / f"{f.id}.png")))
            split_by: dict[str, int] = {}
            for j in np.unique(s.frame_index):
                sel = s.frame_index == j
                for lab in np.unique(s.labels[sel]):
                    g = sel & (s.labels == lab)
                    if len(np.unique(cl[g])) > 1:
                        key = " + ".join(sorted({FINE[int(x)] for x in fine[g]}))
                        split_by[key] = split_by.get(key, 0) + 1
            ari_fine = per_frame_anchor_scores(fine, cl, s.frame_index)["ari"]
            print(f"  groups split in a frame, by the fine classes inside: {dict(sorted(split_by.items(), key=lambda kv: -kv[1]))}")
            print(f"  per-frame ARI against the groups {sc['ari']:.3f}, against the fine classes {ari_fine:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
