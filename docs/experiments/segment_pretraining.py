"""Validation rows of the real recipe with region pseudo-anchors on the unlabelled frames (a prototype, ninth
session; not a library feature unless it passes the rule of docs/experiments/README.md).

The recipe's self-supervised pretraining (two augmentations of one window as positives) and the model-labelled
self-training prototype did not help. This one gives the unlabelled frames the same kind of labels the
annotator gives, from image regions instead of a model (the idea of DetCon, Hénaff et al. 2021, which takes
Felzenszwalb-Huttenlocher segments as free masks): on each of the 60 unlabelled YCOR train frames,
``skimage.segmentation.felzenszwalb`` (scale 100, sigma 0.8, min_size 100, on the frame at 1/4 size) splits the
image; the 6 largest segments each get 4 pseudo-anchors (24 a frame; box = the real anchors' median side) at
random centres whose whole box lies inside the segment; the segment is the label, so two windows of one region
are "same", of two regions "different", within the frame (two regions of one class become false negatives).
The parameters were set by looking at three frames' segment counts and sizes, before any row was read.

Two rows, 3 seeds each, declared before either was read:

- ``regions_then_anchors``: the recipe trains 300 steps on the pseudo-anchors alone, then its usual 300 steps on
  the real anchors from those weights (``offroadlib.method.train.train(..., init_state=...)``);
- ``regions_and_anchors``: the recipe trains once on the real and the pseudo-anchors together (as the
  self-training prototype did with model labels).

Rule (unchanged): a row passes if its mean of the two validation ARIs is at least 0.02 above the recipe's row
of the same machine, and each of its seeds' means lies above every one of the recipe's.

    PYTHONPATH=. .venv/bin/python docs/experiments/segment_pretraining.py OUT [ROW ...]

Appends one JSON line per seed and row to OUT/rows.jsonl (`recipe_table.py` reads it); also prints how pure the
pseudo-anchors are against the training masks (a diagnostic: the masks are never used for training).
"""
from __future__ import annotations

import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.segmentation import felzenszwalb

from offroadlib.data.manifest import load_manifest, save_manifest
from offroadlib.data.records import Anchor
from offroadlib.device import resolve_device
from offroadlib.method.recipe import recipe_from_profile, train_recipe
from offroadlib.method.train import train
from offroadlib.study import real_scores

sys.path.insert(0, str(Path(__file__).parent))
from real_recipe import manifests  # noqa: E402

DOWN, N_SEG, PER = 4, 6, 24


def region_anchors(image: np.ndarray, box: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (M, 2) float32 in full-size pixels, labels (M,))`` from the largest FH segments."""
    small = image[::DOWN, ::DOWN]
    seg = felzenszwalb(small, scale=100, sigma=0.8, min_size=100)
    r = max(1, int(round(box / DOWN)))
    inside = (ndimage.maximum_filter(seg, size=r) == seg) & (ndimage.minimum_filter(seg, size=r) == seg)
    inside[: r // 2 + 1], inside[-(r // 2 + 1):], inside[:, : r // 2 + 1], inside[:, -(r // 2 + 1):] = False, False, False, False
    ids = np.argsort(np.bincount(seg[inside], minlength=seg.max() + 1))[::-1][:N_SEG]
    cen, lab = [], []
    for j, sid in enumerate(ids):  # one draw per segment (at most N_SEG)
        ys, xs = np.nonzero(inside & (seg == sid))
        if len(ys) == 0:
            continue
        pick = rng.choice(len(ys), size=min(len(ys), PER // N_SEG), replace=False)
        cen.append(np.stack([xs[pick], ys[pick]], 1) * DOWN + (DOWN - 1) / 2.0)
        lab.append(np.full(len(pick), j))
    return np.concatenate(cen).astype(np.float32), np.concatenate(lab)


def pseudo_manifest(yc, out: Path, seed: int, keep_real: bool):
    """A copy of ``yc`` whose unlabelled train frames carry region pseudo-anchors (real anchors kept or not)."""
    box = float(np.median([a.box[2] for f in yc.frames for a in f.anchors]))
    rng = np.random.default_rng(seed)
    new = copy.deepcopy(yc)
    pure, n = 0, 0
    for f in new.frames:
        if f.split != "train":
            continue
        if f.anchors:
            if not keep_real:
                f.anchors = []
            continue
        img = new.load_image(f)
        c, lab = region_anchors(img, box, rng)
        if len(np.unique(lab)) < 2:
            continue
        f.anchors = [Anchor(box=(float(x - (box - 1) / 2), float(y - (box - 1) / 2), box, box), label=int(k))
                     for (x, y), k in zip(c, lab)]
        m = yc.load_mask(f)  # diagnostic only: how often a region's windows share its majority class
        cls = m[c[:, 1].astype(int), c[:, 0].astype(int)]
        for k in np.unique(lab):
            v = cls[lab == k]
            pure += np.bincount(v).max()
            n += len(v)
    p = Path(yc.path).with_name(f"manifest_regions_{'and' if keep_real else 'only'}_s{seed}.yaml")
    save_manifest(new, p)
    return load_manifest(p), pure / max(n, 1)


def main(out: Path, rows: list[str]) -> int:
    ms = manifests("../shared/data", out)
    yc = ms["ycor"]
    evals = {"ycor": (yc, "val"), "rugd": (ms["rugd"], "val")}
    log = open(out / "rows.jsonl", "a")
    for row in rows:
        for seed in (0, 1, 2):
            rec = recipe_from_profile("real", {"seed": seed})
            t0 = time.perf_counter()
            if row == "regions_and_anchors":
                m2, purity = pseudo_manifest(yc, out, seed, keep_real=True)
                run = train_recipe(m2, rec, out / "runs" / f"{row}_s{seed}")
                model, cfg = run["model"], run["config"]
            elif row == "regions_then_anchors":
                m2, purity = pseudo_manifest(yc, out, seed, keep_real=False)
                cfg = rec.train_config(yc.calibration.width, resolve_device(rec.device))
                first = train(m2, cfg, out / "runs" / f"{row}_s{seed}" / "regions")
                state = {k: v.detach().clone() for k, v in first.model.state_dict().items()}
                model = train(yc, cfg, out / "runs" / f"{row}_s{seed}" / "model", init_state=state).model
            else:
                raise SystemExit(f"unknown row {row}")
            t_train = time.perf_counter() - t0
            fns = real_scores.model_fns(model, cfg, seed, yc, rec.K, baselines=False)
            sc = real_scores.score_split(fns, evals, rec.K, seed, pixels=False, train_width=yc.calibration.width)
            line = {"data": "ycor", "split": "val", "seed": seed, "sets": {"regions": row},
                    "pseudo_purity": purity, "train_s": t_train, "scores": sc}
            print(json.dumps(line), flush=True)
            log.write(json.dumps(line) + "\n")
            log.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), sys.argv[2:] or ["regions_then_anchors", "regions_and_anchors"]))
