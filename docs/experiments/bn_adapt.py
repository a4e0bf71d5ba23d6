"""BatchNorm statistics re-estimated on unlabelled windows (AdaBN, Li et al. 2016): a probe on the recipe's seed models.

    PYTHONPATH=. .venv/bin/python docs/experiments/bn_adapt.py RUNS DATA

RUNS holds the recipe row's models (RUNS/ycor_default_s<seed>/model, from `real_recipe.py row --data ycor --split val
--seeds 0 1 2 --out OUT`: RUNS = OUT/runs, DATA = OUT/data). No training. The encoder's BatchNorm layers keep the
running statistics of the training batches: windows at the 12 annotated frames' anchors. Each variant replaces them
by statistics of a grid of windows (32 across, the clip as trained, no labels), then embeds with the recipe's views,
fits K-means (K = 6) on the YCOR training anchors and scores the YCOR and RUGD validation anchors (mean per-frame
ARI), as the recipe row does:

- ``recipe``: the trained statistics (the recipe row's score, recomputed here);
- ``drive``: statistics of the grid over all 72 YCOR training frames, labelled or not, used everywhere;
- ``target``: ``drive`` for the training anchors and centres; each scored split's own frames (the drive being
  segmented, no labels) for its anchors;
- ``frame``: every frame's own grid, for its own anchors (training frames included).

Rule (declared before this ran, the recipe rows' rule): a variant passes if the mean of its two validation ARIs is
at least 0.02 above the recipe's and each seed's mean lies above the recipe's highest seed.
"""
from __future__ import annotations

import copy
import dataclasses
import sys

import numpy as np
import torch

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import EncoderEmbed, embed_anchors, to_image_tensor
from offroadlib.method.patches import compose


def grid(w: int, h: int) -> torch.Tensor:
    xs, ys = np.arange(w / 64, w, w / 32), np.arange(w / 64, h, w / 32)
    return torch.as_tensor(np.stack([g.ravel() for g in np.meshgrid(xs, ys)], 1).astype(np.float32))


@torch.no_grad()
def estimate(model, cfg, images) -> torch.nn.Module:
    """A copy of ``model`` whose BatchNorm statistics are the average over ``images``' window grids."""
    m = copy.deepcopy(model)
    bns = [b for b in m.modules() if isinstance(b, torch.nn.modules.batchnorm._BatchNorm)]
    for b in bns:
        b.reset_running_stats()
        b.momentum = None  # cumulative average over the batches below
    m.eval()
    for b in bns:
        b.train()
    for im in images:
        img = to_image_tensor(im, torch.device("cpu"))
        c = grid(img.shape[-1], img.shape[-2])
        m(compose(img[None], c, torch.zeros(len(c), dtype=torch.long), cfg.fg_size, cfg.bg_scale, cfg.input_size))
    return m.eval()


class FrameEmbed(EncoderEmbed):
    """Per call (one frame), BatchNorm statistics of that frame's own grid, then the usual embedding."""

    def __call__(self, image, centers):
        return EncoderEmbed(estimate(self.model, self.cfg, [image]), self.cfg, self.batch)(image, centers)


def at(cfg, m, train_w):
    return dataclasses.replace(cfg, fg_size=cfg.fg_size * m.calibration.width / train_w)


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    train_imgs = [yc.load_image(f) for f in yc.frames if f.split == "train"]
    print(f"training frames for 'drive': {len(train_imgs)}", flush=True)
    res: dict[str, list[tuple[float, float]]] = {}
    for seed in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{seed}/model")
        drive = estimate(model, cfg, train_imgs)
        for name in ("recipe", "drive", "target", "frame"):
            src = model if name == "recipe" else drive
            if name == "frame":
                tr = embed_anchors(FrameEmbed(model, cfg), yc, "train")
            else:
                tr = embed_anchors(EncoderEmbed(src, cfg), yc, "train")
            c0 = fit_centres(tr.features, 6, seed)
            aris = []
            for m in (yc, ru):
                c = at(cfg, m, tw)
                if name == "frame":
                    fn = FrameEmbed(model, c)
                elif name == "target":
                    fn = EncoderEmbed(estimate(model, c, [m.load_image(f) for f in m.frames if f.split == "val"]), c)
                else:
                    fn = EncoderEmbed(src, c)
                aris.append(anchor_scores(embed_anchors(fn, m, "val"), c0)["ari"])
            res.setdefault(name, []).append(tuple(aris))
            print(f"seed {seed} {name}: ycor val ARI {aris[0]:.3f}, rugd val ARI {aris[1]:.3f}, "
                  f"mean {np.mean(aris):.3f}", flush=True)
    base = [np.mean(a) for a in res["recipe"]]
    for name, rows in res.items():
        means = [float(np.mean(a)) for a in rows]
        y, r = np.mean([a[0] for a in rows]), np.mean([a[1] for a in rows])
        ok = np.mean(means) >= np.mean(base) + 0.02 and min(means) > max(base)
        worse = max(means) < min(base)
        verdict = "-" if name == "recipe" else ("passes" if ok else "worse (ranges separate)" if worse
                                                 else "does not pass")
        print(f"SUMMARY {name}: ycor {y:.3f}, rugd {r:.3f}, mean {np.mean(means):.3f} "
              f"[{min(means):.3f}, {max(means):.3f}]  rule: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
