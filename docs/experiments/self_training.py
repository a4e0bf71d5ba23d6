"""A validation row of the real recipe with self-training (a prototype, not a library feature: it did not pass
the rule of docs/experiments/README.md, so nothing of it went into the library).

For each seed, the recipe model of that seed (MODELS/ycor_default_s<seed>/model: the rows of
`real_recipe.py row --data ycor --split val --seeds 0 1 2`) labels the 60 unlabelled YCOR train frames:
windows of the anchor box side on a grid, assigned to the K-means centres of the training anchors; 20 of
them become pseudo-anchors, balanced over clusters (each cluster's windows, clusters with >= 3, ranked by
the top-1 minus top-2 cosine margin and taken rank by rank). The recipe then retrains from scratch, same
seed, on the real and the pseudo anchors together, and is scored like every row (YCOR val, RUGD val).

    PYTHONPATH=. .venv/bin/python docs/experiments/self_training.py OUT MODELS [PER_FRAME]

Appends one JSON line per seed to OUT/rows.jsonl (`recipe_table.py` reads it).
"""
import copy
import json
import sys
import time
from pathlib import Path
import numpy as np
from offroadlib.data.manifest import load_manifest, save_manifest
from offroadlib.data.records import Anchor
from offroadlib.method.checkpoint import load_model
from offroadlib.method.embed import encoder_embed_fn, train_centres
from offroadlib.method.cluster import normalize_rows
from offroadlib.method.recipe import recipe_from_profile, train_recipe
from offroadlib.study import real_scores
sys.path.insert(0, str(Path(__file__).parent))
from real_recipe import manifests  # noqa: E402

OUT, MODELS = Path(sys.argv[1]), sys.argv[2]
PER = int(sys.argv[3]) if len(sys.argv) > 3 else 20
ms = manifests("../shared/data", OUT)
yc = ms["ycor"]
log = open(OUT / "rows.jsonl", "a")
for seed in [0, 1, 2]:
    model, cfg = load_model(f"{MODELS}/ycor_default_s{seed}/model")
    fn = encoder_embed_fn(model, cfg)
    C = train_centres(fn, yc, 6, seed)[0]
    box = float(np.median([a.box[2] for f in yc.frames for a in f.anchors]))
    w, h = yc.calibration.image_size
    xs = np.arange(box / 2, w - box / 2, box); ys = np.arange(box / 2, h - box / 2, box)
    X, Y = np.meshgrid(xs, ys); grid = np.stack([X.ravel(), Y.ravel()], 1).astype(np.float32)
    new = copy.deepcopy(yc)
    n_pseudo = 0; n_fr = 0
    for f in new.frames:
        if f.split != "train" or f.anchors:
            continue
        z = normalize_rows(np.asarray(fn(new.load_image(f), grid), np.float32))
        s = z @ C.T
        top = np.sort(s, 1)
        margin = top[:, -1] - top[:, -2]
        lab = s.argmax(1)
        # balanced over clusters: each cluster's windows ranked by margin, then taken rank by rank
        order = np.lexsort((-margin, lab))
        rank = np.empty(len(lab), int)
        for c in np.unique(lab):
            idx = order[lab[order] == c]
            rank[idx] = np.arange(len(idx)) if len(idx) >= 3 else 10 ** 6
        keep = np.lexsort((-margin, rank))[:PER]
        keep = keep[rank[keep] < 10 ** 6]
        if len(np.unique(lab[keep])) < 2:
            continue
        f.anchors = [Anchor(box=(float(grid[i, 0] - (box - 1) / 2), float(grid[i, 1] - (box - 1) / 2), box, box), label=int(lab[i])) for i in keep]
        n_pseudo += len(keep); n_fr += 1
    p = Path(yc.path).with_name(f"manifest_pseudo_s{seed}.yaml")
    save_manifest(new, p)
    m2 = load_manifest(p)
    rec = recipe_from_profile("real", {"seed": seed})
    t0 = time.perf_counter()
    run = train_recipe(m2, rec, OUT / "runs" / f"self_s{seed}")
    t_train = time.perf_counter() - t0
    fns = real_scores.model_fns(run["model"], run["config"], seed, yc, rec.K, baselines=False)
    sc = real_scores.score_split(fns, {"ycor": (yc, "val"), "rugd": (ms["rugd"], "val")}, rec.K, seed, pixels=False,
                                 train_width=yc.calibration.width)
    line = {"data": "ycor", "split": "val", "seed": seed, "sets": {"self_training": f"{PER} pseudo-anchors"},
            "pseudo_frames": n_fr, "pseudo_anchors": n_pseudo, "train_s": t_train, "scores": sc}
    print(json.dumps(line), flush=True); log.write(json.dumps(line) + "\n"); log.flush()
