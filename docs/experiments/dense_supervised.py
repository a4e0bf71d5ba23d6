"""Could any window classifier of this encoder reach the issue's 0.70 on unseen YCOR groups? A fully supervised
ceiling (fourteenth session; a probe that cheats on purpose, validation frames only, no recipe choice).

    PYTHONPATH=. .venv/bin/python docs/experiments/dense_supervised.py RUNS DATA [--steps 1000]

RUNS / DATA as for feature_limits.py (the recipe's seed models give the window geometry: clip, background,
input size, views, augmentation). The method learns from same / different clicks on 12 frames. This probe
gives the same encoder (architecture, input, augmentation, Adam at the recipe's rate) far more: the grouped
class of every pixel of the training masks (smooth, loose ground, grass, vegetation, obstacle, water). It is
trained with cross-entropy on class-balanced windows (a cosine classifier: unit embedding against unit class
weights, temperature 0.07), ``--steps`` steps of 128 windows, and read out two ways on the validation anchors,
scored with the per-frame anchor ARI as every recipe row is:

- ``pred``: each anchor's predicted class (the supervised classifier itself);
- ``kmeans``: the method's own read-out of the new features, K-means (K = 6) on the YCOR training anchors.

Rows (declared here before any was run):
- ``dense72``: the masks of all 72 YCOR training frames (the 12 annotated and the 60 unlabelled);
- ``dense12``: the masks of the 12 annotated training frames only (the frames the method's clicks are on).
Three seeds each (0, 1, 2). Reading: if ``dense72 pred`` stays under 0.70 on the YCOR validation groups, no
window classifier of this encoder at this input reaches the target even with every pixel of every training
frame labelled, and the gap is not in the weak labels. If it lies well above, the weak labels are the limit.

Read (``dense_supervised_14.log``): after 1000 steps ``dense72 pred`` 0.448 [0.435, 0.458] on YCOR val, under the
recipe's 0.487. A smoke run of 50 steps (seed 0) had shown 0.535, so the 1000 steps may overfit. Follow-up rows,
declared after those were read and before these ran (``dense_supervised_sweep_14.log``):
- ``--rows dense72 --steps 50 100 200 400``: one 400-step training a seed, read out after each count; the best
  count is chosen on the validation frames themselves, so the figure is an optimistic ceiling by construction.
  ``ycor train pred`` (the training anchors) checks that the classifier fits at all;
- the same at ``--input-size 64`` (conv3-conv5 on 7 x 7 maps instead of 3 x 3), a ceiling for a larger input.

The first seed of that sweep showed the training anchors' ``pred`` falling as training went on (0.541 after 50
steps, 0.185 after 400) while the loss fell: the class-balanced draw gives obstacle and water a sixth of the
windows each from a few pixels, and the classifier then calls a quarter of all anchors obstacle (60 of 240,
where the masks have 3). The sweep was stopped there. Declared before rerunning it: the same sweep with
``--natural`` (windows uniform over the labelled pixels, so the classes come at their share of the frames, as
the simulated annotator's clicks roughly do), first at input 32, then at 64.

Read (``dense_supervised_sweep_14.log``; the balanced seed-0 lines: ``dense_supervised_balanced_sweep_14.log``): at
input 32 the natural draw falls with training as the balanced one did (YCOR val ``pred`` 0.421 after 50 steps, 0.228
after 400; the training anchors 0.442 and 0.200). At input 64 it rises: 0.231 after 50 steps, 0.517 [0.489, 0.547]
after 400 (training anchors 0.528), still climbing. Declared after that was read, before it ran
(``dense_supervised_64_14.log``): input 64, natural draw, read out after 400, 800 and 1600 steps, seeds 0-2.

Read: YCOR val ``pred`` 0.517 [0.489, 0.547] after 400 steps, 0.464 after 800, 0.480 [0.417, 0.552] after 1600
(``kmeans`` 0.448, 0.447, 0.489); the training anchors' ``pred`` 0.528, 0.501, 0.547. No supervised row reaches
the contrastive recipe's 0.487 by a margin, and none comes near 0.70 (README, "Fourteenth session").
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from offroadlib.data.manifest import load_manifest
from offroadlib.data.splits import frames_of
from offroadlib.device import use_bf16
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.augment import apply_params, draw_params
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn
from offroadlib.method.encoder import build_model
from offroadlib.method.patches import ScaledFrames, to_image_tensor

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import print_rows  # noqa: E402

STRIDE = 8  # candidate window centres: every 8th pixel of the masks, jittered within the cell
BATCH, TAU, N_CLASSES = 128, 0.07, 6


def candidates(masks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``(M, 3)`` [frame, x, y] of the grid cells with a class, and ``(M,)`` their class."""
    cells, cls = [], []
    for i, m in enumerate(masks):  # one pass per frame
        ys, xs = np.mgrid[STRIDE // 2:m.shape[0]:STRIDE, STRIDE // 2:m.shape[1]:STRIDE]
        c = m[ys, xs].ravel()
        keep = c < N_CLASSES
        cells.append(np.stack([np.full(keep.sum(), i), xs.ravel()[keep], ys.ravel()[keep]], 1))
        cls.append(c[keep])
    return np.concatenate(cells), np.concatenate(cls).astype(np.int64)


def train_classifier(man, frames, cfg, seed: int, at, probe, balanced: bool = True) -> None:
    """Train ``max(at)`` steps; after each step count in ``at`` call ``probe(model (eval mode), w (C, D) unit class
    weights, loss, step)`` (Adam at a constant rate, so the state after n steps is that of an n-step training)."""
    torch.manual_seed(seed)
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed + 1)
    ims = [to_image_tensor(man.load_image(f)) for f in frames]
    cells, cls = candidates([man.load_mask(f) for f in frames])
    by_class = [np.flatnonzero(cls == c) for c in range(N_CLASSES) if (cls == c).any()]
    sf = ScaledFrames(torch.stack(ims), [cfg.fg_size, cfg.fg_size * cfg.bg_scale], cfg.input_size)
    model = build_model(cfg)
    w = torch.nn.Parameter(0.01 * torch.randn(N_CLASSES, cfg.dim, generator=torch.Generator().manual_seed(seed)))
    opt = torch.optim.Adam([*model.parameters(), w], lr=cfg.lr)
    bf16 = use_bf16(cfg.bf16, torch.device("cpu"))
    model.train()
    for step in range(1, max(at) + 1):  # one batch of windows a step
        if balanced:
            pick = np.concatenate([rng.choice(ix, BATCH // len(by_class) + 1) for ix in by_class])[:BATCH]
        else:  # uniform over the labelled pixels: the classes at their share of the frames
            pick = rng.integers(0, len(cls), BATCH)
        xy = cells[pick, 1:] + rng.uniform(-STRIDE / 2, STRIDE / 2, (len(pick), 2))
        x = sf.compose(torch.as_tensor(xy, dtype=torch.float32), torch.as_tensor(cells[pick, 0]),
                       cfg.fg_size, cfg.bg_scale)
        x = apply_params(x, draw_params(x.shape[0], cfg.augment, gen), cfg.augment_impl)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            z = model(x).float()
        loss = F.cross_entropy(z @ F.normalize(w, dim=1).T / TAU, torch.as_tensor(cls[pick]))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step in at:
            model.eval()
            probe(model, F.normalize(w.detach(), dim=1).numpy(), float(loss.detach()), step)
            model.train()


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("runs")
    p.add_argument("data")
    p.add_argument("--steps", type=int, nargs="+", default=[1000], help="read out after each of these step counts")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--natural", action="store_true", help="windows uniform over labelled pixels, not class-balanced")
    p.add_argument("--input-size", type=int, default=None, help="the encoder's input (default: the recipe's, 32)")
    p.add_argument("--rows", nargs="+", default=["dense72", "dense12"], choices=("dense72", "dense12"))
    a = p.parse_args()
    torch.set_num_threads(2)
    yc = load_manifest(f"{a.data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{a.data}/grouped/rugd/manifest.yaml")
    tw = yc.calibration.width
    rows: dict[str, list[float]] = {}
    for seed in a.seeds:
        _, cfg = load_model(f"{a.runs}/ycor_default_s{seed}/model")
        if a.input_size:
            cfg = dataclasses.replace(cfg, input_size=a.input_size)
        for name in a.rows:
            frames = frames_of(yc, "train", annotated=name == "dense12")
            t0 = time.perf_counter()

            def probe(model, w, loss, step):
                tag = name if len(a.steps) == 1 else f"{name} {step:4d} steps"
                fn = encoder_embed_fn(model, cfg)
                tr = embed_anchors(fn, yc, "train")
                c = fit_centres(tr.features, 6, seed)
                # pred: the unit class weights as the centres of the argmax-cosine assignment
                rows.setdefault(f"{tag} ycor train pred", []).append(anchor_scores(tr, w)["ari"])
                for dn, m in (("ycor", yc), ("rugd", ru)):
                    s = embed_anchors(embed_at_width(fn, m.calibration.width, tw), m, "val")
                    rows.setdefault(f"{tag} {dn} val pred", []).append(anchor_scores(s, w)["ari"])
                    rows.setdefault(f"{tag} {dn} val kmeans", []).append(anchor_scores(s, c)["ari"])
                print(f"seed {seed} {tag}: {len(frames)} frames, loss {loss:.3f}, {time.perf_counter() - t0:.0f} s; "
                      + ", ".join(f"{k} {v[-1]:.3f}" for k, v in rows.items() if k.startswith(tag)), flush=True)

            train_classifier(yc, frames, cfg, seed, set(a.steps), probe, not a.natural)
    print_rows(rows, 40)
    return 0


if __name__ == "__main__":
    sys.exit(main())
