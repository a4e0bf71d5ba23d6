"""A fully convolutional encoder over the whole frame, trained on the same anchors (seventeenth session; a prototype,
validation only; not a library feature unless it passes the rule of docs/experiments/README.md).

    PYTHONPATH=. .venv/bin/python docs/experiments/dense_fcn.py DATA [--rows ROW ...] [--seeds 0 1 2]
        [--steps 600] [--runs OUT/runs] [--models DIR] [--log dense_fcn_rows_17.jsonl]
    PYTHONPATH=. .venv/bin/python docs/experiments/dense_fcn.py --table ROWS.jsonl

DATA is ``real_recipe.py``'s data folder (``OUT/data`` of ``real_recipe.py row --data ycor --split val --seeds 0 1 2
--out OUT``), read through ``region_pooling.validation_sets``.

Why. Every change to the window encoder's training has stayed within the seeds' spread, and the fourteenth session's
probe with the same windows and dense class labels of all 72 YCOR training frames (``dense_supervised.py``) reached
only about 0.52 on the validation groups. So what a window can see may be the limit, not the labels: a 51 px clip and
its 4x background never see where in the scene they lie, nor the surface around them beyond that. A fully
convolutional network over the whole frame (the way dense self-supervised segmentation is done today) gives each
pixel a receptive field of a large part of the frame, and costs one pass a frame instead of one a window.

The encoder (``DenseFCN``): the frame resized to 512 px width; four stride-2 stages of two 3x3 convolutions with
BatchNorm and ReLU (32, 64, 128, 128 channels; the last two convolutions of the fourth stage dilated 2 and 4), a
feature pyramid back to stride 4 (64 channels, lateral 1x1 convolutions, nearest upsampling) and a 3x3 + 1x1 head to
D = 32. An anchor's feature is the map at its centre (bilinear), unit length. 0.79 M parameters.

Rows, declared before any was read (seeds 0, 1, 2; Adam lr 1e-3 on a cosine schedule, batch 4 frames, ``--steps``):

| row | what |
|---|---|
| anchors | trained on the 12 annotated YCOR training frames' anchors only, as the recipe is: each step, 4 frames, each a random crop (40-100 % of the frame's area, its aspect, ``kornia`` crop-and-resize to 256 x 480) mirrored left-right with p 0.5; 8 points drawn in the central half of each anchor box carry its label; the loss is the supervised contrastive loss within each frame (positives: the frame's other points of the same label; denominator: the frame's other points; tau 0.1), as ``losses.frame_supcon`` does for windows. No colour change (every colour jitter lowered the recipe) |
| ceiling | a probe that cheats on purpose (as ``dense_supervised.py`` does): the same network and crops, trained with cross-entropy on the grouped class masks of all 72 YCOR training frames (a 1x1 classifier on the D-dim map; void pixels ignored). Scored both by K-means of its D-dim features and by its predicted class. No choice is made from it |

Three more rows, declared after the ``anchors`` row and the first ``ceiling`` seed were read (``anchors``: YCOR 0.536,
RUGD 0.631, mean 0.584, training-frame ARI 0.99-1.0; ``ceiling`` seed 0: YCOR 0.639). The network reaches a higher
YCOR score than any window row, transfers to RUGD less well, and fits its 12 training frames perfectly. So: two
ways to make it lean less on where a surface lies in the frame, and the two encoders together.

| row | what |
|---|---|
| anchors_crop15 | ``anchors`` with crops of 15-100 % of the frame's area (more zoom, so position and scale say less) |
| anchors_vflip | ``anchors`` with upside-down mirroring too (p 0.5), as the window recipe trains (there it was worth 0.1) |
| pair | the recipe's window model of the same seed (``--runs``) and the ``anchors`` network, unit embeddings side by side |

``pair`` was read next: YCOR 0.511 [0.505, 0.517], RUGD 0.721 [0.658, 0.778], mean 0.616 [0.585, 0.647]. Its mean is
0.030 above the recipe's, but seed 2 (0.585) lies under the recipe's highest seed (0.614), so the recipe rule does
not pass it; as for ``dim=16`` and ``supcon`` before it, the eleventh session's second rule decides. Declared here,
before any seed 3-8 was trained for it and before ``anchors_crop15`` and ``anchors_vflip`` were read:
``confirm_row.py dense_pair_confirm_rows_17.jsonl runs/fresh38/rows.jsonl 3 4 5 6 7 8``, where the base is the
recipe retrained on this machine for seeds 3-8 (``real_recipe.py row --data ycor --split val --cross --no-pixels
--no-baselines --seeds 3 4 5 6 7 8 --out runs/fresh38``) and the row is ``pair`` with those window models and new
networks of seeds 3-8 (``--rows pair --seeds 3 4 5 6 7 8 --runs runs/fresh38/runs --recipe-log
dense_pair_confirm_rows_17.jsonl``). It passes if the mean paired difference is at least 0.02 and its 95 % bootstrap
interval lies above 0.

Two more changes, declared while the confirmation ran (before any of its seeds or these rows was read), each also
scored side by side with the window model of the same seed (``pair``; ``pair_consist``):

| row | what |
|---|---|
| ``--steps 300`` (rows ``anchors``, ``pair``) | half the steps, the window recipe's length: the network fits its 12 frames perfectly by 600 |
| anchors_consist | ``anchors`` plus view consistency on all 72 YCOR training frames, labelled or not: each step 2 of them, 256 random points each, two independent crops (the same kind) of the frame; the loss adds 1 - cos of one point's features in the two views (each side's target held fixed, stop-gradient), weight 1. It uses the unlabelled frames without negatives (the contrastive pretraining of windows failed, its negatives being often the same surface), and asks a point's feature to stay the same under another crop and zoom, so it depends less on where the point lies in the frame |

Read (seeds 0-2): ``anchors`` at 300 steps 0.567 [0.520, 0.605], ``pair`` at 300 steps 0.628 [0.613, 0.656] (seed 2,
0.6131, just under 0.6138), ``anchors_consist`` 0.590 [0.578, 0.612], ``pair_consist`` 0.642 [0.629, 0.662], which
passes the recipe rule outright. It is the best of several rows read on the same seeds, so it goes to fresh seeds
too. Declared before any of its seeds 3-8 was trained: ``--rows pair_consist --seeds 3 4 5 6 7 8 --runs
runs/fresh38/runs --models runs/fcn_models --recipe-log dense_pair_consist_confirm_rows_17.jsonl``, then
``confirm_row.py dense_pair_consist_confirm_rows_17.jsonl recipe_rows_38_17.jsonl 3 4 5 6 7 8`` (the same rule as
``pair``'s). Against ``pair`` on the same seeds 3-8 the paired difference is printed too
(``confirm_row.py dense_pair_consist_confirm_rows_17.jsonl dense_pair_confirm_rows_17.jsonl``), for the question
whether the consistency term adds to the pair; it is read under the same rule.

Scoring is the recipe's: K = 6 K-means centres (``fit_centres``) on the YCOR training anchors' features, and mean
per-frame anchor ARI (``anchor_scores``) on the YCOR validation groups and the RUGD validation sequences (resized to
the same 512 px width, so a box covers the same share of the frame as in ``embed_at_width``).

The rule is the recipe's (``recipe_table.verdict``), against the recipe row of the same machine (``runs/fresh``, seeds
0-2: YCOR 0.487, RUGD 0.686, mean 0.586 [0.553, 0.614]; its per-seed means are written into ``BASE`` below): a row
passes only if the mean of its two validation ARIs is at least 0.02 higher and every seed's mean lies above every
seed's mean of the recipe. No test split is read here.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import kornia
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from offroadlib.config import FrameConfig
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.frame_net import FrameEmbed, FrameNet, frame_input, pair, sample_points
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from recipe_table import verdict  # noqa: E402
from region_pooling import TABLE_HEAD, table_line, validation_sets  # noqa: E402

BASE = [(0.4548092815094569 + 0.7728809074931358) / 2, (0.47523242777067015 + 0.6298916537127355) / 2,
        (0.5307042045785337 + 0.6550674545442917) / 2]  # runs/fresh/rows.jsonl, seeds 0, 1, 2
WORK_WIDTH, CROP, DIM, POINTS, TAU = 512, (256, 480), 32, 8, 0.1
ROWS = ("anchors", "ceiling", "anchors_crop15", "anchors_vflip", "pair", "anchors_consist", "pair_consist")


class DenseFCN(FrameNet):
    """``(B, 3, H, W)`` in [0, 1] -> ``(B, D, H/4, W/4)`` feature map (not normalised): the library's ``FrameNet``
    (which this prototype became, eighteenth session), plus the ``ceiling`` probe's 1x1 classifier. Built in the
    same order as before, so it initialises as the prototype did and loads its saved networks."""

    def __init__(self, dim: int = DIM, classes: int = 0) -> None:
        super().__init__(FrameConfig(dim=dim))
        self.classifier = nn.Conv2d(dim, classes, 1) if classes else None


sample, DenseEmbed = sample_points, FrameEmbed  # the library's, which this prototype became (the same operations)


def to_tensor(image: np.ndarray) -> torch.Tensor:
    """``(H, W, 3)`` uint8 -> ``(1, 3, h, 512)`` float in [0, 1] (the library's ``frame_input``)."""
    return frame_input(image, WORK_WIDTH)


def frame_supcon(z: torch.Tensor, labels: torch.Tensor, tau: float = TAU) -> torch.Tensor:
    """Supervised contrastive loss of one frame's points ``z (N, D)`` unit, ``labels (N,)``."""
    sim = z @ z.T / tau
    eye = torch.eye(len(z), dtype=torch.bool)
    logp = sim.masked_fill(eye, -1e9).log_softmax(1)
    pos = (labels[:, None] == labels[None]) & ~eye
    has = pos.any(1)
    return -((logp * pos).sum(1)[has] / pos.sum(1)[has]).mean()


def crops(gen: torch.Generator, h: int, w: int, n: int, lo: float = 0.4) -> torch.Tensor:
    """``n`` random crop boxes ``(n, 4)`` [x0, y0, cw, ch] of ``lo``-100 % of an ``h x w`` image's area, its aspect."""
    s = (lo + (1 - lo) * torch.rand(n, generator=gen)).sqrt()
    cw, ch = s * w, s * h
    return torch.stack([torch.rand(n, generator=gen) * (w - cw), torch.rand(n, generator=gen) * (h - ch), cw, ch], 1)


def augment(gen: torch.Generator, images: list[torch.Tensor], pts: list[torch.Tensor], lo: float = 0.4,
            vflip: bool = False):
    """Crop-and-resize (kornia) and mirror (left-right, and upside down with ``vflip``; p 0.5 each) a batch of frames
    ``(1, 3, h, w)`` and their points ``(N, 2)``; returns ``(B, 3, 256, 480)`` and per frame the kept points and a
    mask of which were kept."""
    h, w = images[0].shape[-2:]
    box = crops(gen, h, w, len(images), lo)
    x0, y0, cw, ch = box.unbind(1)
    corners = torch.stack([torch.stack([x0, y0], 1), torch.stack([x0 + cw, y0], 1),
                           torch.stack([x0 + cw, y0 + ch], 1), torch.stack([x0, y0 + ch], 1)], 1)  # (B, 4, 2)
    out = kornia.geometry.transform.crop_and_resize(torch.cat(images), corners, CROP)
    flip = torch.rand(len(images), generator=gen) < 0.5
    out = torch.where(flip[:, None, None, None], out.flip(-1), out)
    vf = torch.rand(len(images), generator=gen) < 0.5 if vflip else torch.zeros(len(images), dtype=torch.bool)
    out = torch.where(vf[:, None, None, None], out.flip(-2), out)
    kept, masks = [], []
    for i, p in enumerate(pts):  # one frame at a time (a few hundred points each)
        q = torch.stack([(p[:, 0] - x0[i]) * CROP[1] / cw[i], (p[:, 1] - y0[i]) * CROP[0] / ch[i]], 1)
        if flip[i]:
            q[:, 0] = CROP[1] - q[:, 0]
        if vf[i]:
            q[:, 1] = CROP[0] - q[:, 1]
        m = (q[:, 0] > 0) & (q[:, 0] < CROP[1]) & (q[:, 1] > 0) & (q[:, 1] < CROP[0])
        kept.append(q[m])
        masks.append(m)
    return out, kept, masks


def train(row: str, yc, seed: int, steps: int) -> tuple[DenseFCN, float]:
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    lo, vflip = (0.15 if row == "anchors_crop15" else 0.4), row == "anchors_vflip"
    if row.startswith("anchors"):
        frames = yc.frames_with_anchors("train")
    else:
        frames = [f for f in yc.frames if f.split == "train"]
    images = [to_tensor(yc.load_image(f)) for f in frames]
    s = WORK_WIDTH / yc.calibration.width
    if row.startswith("anchors"):
        boxes = [torch.as_tensor(f.anchor_boxes(), dtype=torch.float32) * s for f in frames]
        labels = [torch.as_tensor(f.anchor_labels()) for f in frames]
    else:
        masks = [torch.as_tensor(yc.load_mask(f).astype(np.int64)) for f in frames]
    consist = row == "anchors_consist"
    if consist:  # every training frame, labelled or not, for the view-consistency term
        unl = [to_tensor(yc.load_image(f)) for f in yc.frames if f.split == "train"]
    model = DenseFCN(classes=0 if row.startswith("anchors") else len(yc.class_table()))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    t0 = time.perf_counter()
    model.train()
    for step in range(steps):
        pick = torch.randperm(len(frames), generator=gen)[:4].tolist()
        if row.startswith("anchors"):
            pts, labs = [], []
            for i in pick:  # POINTS draws in the central half of each box
                b = boxes[i]
                u = torch.rand(len(b), POINTS, 2, generator=gen) * 0.5 + 0.25
                pts.append((b[:, None, :2] + u * b[:, None, 2:]).reshape(-1, 2))
                labs.append(labels[i].repeat_interleave(POINTS))
            x, kept, keep = augment(gen, [images[i] for i in pick], pts, lo, vflip)
            if consist:
                upick = torch.randperm(len(unl), generator=gen)[:2].tolist()
                hw = torch.tensor([float(unl[0].shape[-1]), float(unl[0].shape[-2])])
                up = [torch.rand(256, 2, generator=gen) * hw for _ in upick]
                x1, k1, m1 = augment(gen, [unl[i] for i in upick], up, lo, vflip)
                x2, k2, m2 = augment(gen, [unl[i] for i in upick], up, lo, vflip)
                fall = model(torch.cat([x, x1, x2]))
                fmap, f1, f2 = fall[:len(pick)], fall[len(pick):len(pick) + 2], fall[len(pick) + 2:]
            else:
                fmap = model(x)
            loss = torch.stack([frame_supcon(sample(fmap[j:j + 1], kept[j], CROP), labs[j][keep[j]])
                                for j in range(len(pick))]).mean()
            if consist:  # one point seen in two views: the same feature (each side's target held fixed)
                cons = []
                for j in range(2):
                    both = m1[j] & m2[j]
                    a = sample(f1[j:j + 1], k1[j][both[m1[j]]], CROP)
                    b = sample(f2[j:j + 1], k2[j][both[m2[j]]], CROP)
                    cons.append(1 - 0.5 * ((a * b.detach()).sum(1) + (a.detach() * b).sum(1)).mean())
                loss = loss + torch.stack(cons).mean()
        else:
            h, w = images[0].shape[-2:]
            ys, xs = torch.meshgrid(torch.arange(2, h, 4.0), torch.arange(2, w, 4.0), indexing="ij")
            grid = torch.stack([xs.ravel(), ys.ravel()], 1)  # one point per 4x4 cell of the work image
            x, kept, keep = augment(gen, [images[i] for i in pick], [grid] * len(pick))
            fmap = model(x)
            losses = []
            for j, i in enumerate(pick):
                g = grid[keep[j]] / s  # the kept points in the mask's pixels
                mh, mw = masks[i].shape
                y = masks[i][g[:, 1].long().clamp(0, mh - 1), g[:, 0].long().clamp(0, mw - 1)]
                logits = model.classifier(sample(fmap[j:j + 1], kept[j], CROP).T[None, :, :, None])[0, :, :, 0].T
                losses.append(F.cross_entropy(logits, y, ignore_index=255))
            loss = torch.stack(losses).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % 100 == 0 or step == steps - 1:
            print(f"{row} seed {seed} step {step} loss {loss.item():.4f} {time.perf_counter() - t0:.0f} s", flush=True)
    return model.eval(), time.perf_counter() - t0


def predicted_ari(model: DenseFCN, m) -> float:
    """Mean per-frame anchor ARI of the ceiling's predicted classes on ``m``'s validation frames: its 1x1 classifier
    on the unit features at the anchors' centres, as it was trained."""
    from offroadlib.evaluation.metrics import per_frame_anchor_scores

    a = embed_anchors(DenseEmbed(model), m, "val")
    w, b = model.classifier.weight[:, :, 0, 0].detach().numpy(), model.classifier.bias.detach().numpy()
    pred = (a.features @ w.T + b).argmax(1)
    return float(per_frame_anchor_scores(a.labels, pred, a.frame_index)["ari"])


def table(path: str) -> int:
    rows: dict[str, dict[int, list[float]]] = {}
    for line in Path(path).read_text().splitlines():
        r = json.loads(line)
        name = r["row"] if r.get("steps", 600) == 600 else f"{r['row']} ({r['steps']} steps)"
        name += " (fresh seeds 3-8)" if r["seed"] >= 3 else ""
        rows.setdefault(name, {})[r["seed"]] = [r["ycor_val_ari"], r["rugd_val_ari"]]
    print(f"recipe (this machine): mean {np.mean(BASE):.3f} [{min(BASE):.3f}, {max(BASE):.3f}]")
    print(TABLE_HEAD)
    for name, by_seed in rows.items():
        print(table_line(name, by_seed, lambda m: "probe" if name == "ceiling" else "confirm_row.py" if "fresh" in name
                         else verdict(m, BASE)))
    return 0


def Pair(window, dense):  # noqa: N802  (the rows' name for it)
    """EmbedFn: a window model's and the FCN's unit embeddings side by side (the library's ``frame_net.pair``)."""
    return lambda image, centers: pair(window(image, centers), dense(image, centers))


def fcn_model(row: str, yc, seed: int, steps: int, models: Path | None) -> tuple[DenseFCN, float]:
    """Train ``row``'s network, or load it from ``models/<row>_s<seed>_<steps>.safetensors``, where it is saved."""
    from safetensors.torch import load_file, save_file

    path = None if models is None else models / f"{row}_s{seed}_{steps}.safetensors"
    if path is not None and path.exists():
        model = DenseFCN(classes=0 if row.startswith("anchors") else len(yc.class_table()))
        model.load_state_dict(load_file(str(path)))
        return model.eval(), 0.0
    model, secs = train(row, yc, seed, steps)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(tmp))
        tmp.replace(path)
    return model, secs


def score(row: str, fn, yc, ru, tw: int, seed: int, window=None) -> dict:
    """K = 6 centres on the YCOR training anchors, mean per-frame anchor ARI on both validation sets."""
    fns = {m.path: fn if window is None else Pair(embed_at_width(window, m.calibration.width, tw), fn)
           for m in (yc, ru)}
    tr = embed_anchors(fns[yc.path], yc, "train")
    c = fit_centres(tr.features, 6, seed)
    sc = [anchor_scores(embed_anchors(fns[m.path], m, "val"), c)["ari"] for m in (yc, ru)]
    return {"row": row, "seed": seed, "ycor_val_ari": sc[0], "rugd_val_ari": sc[1],
            "ycor_train_ari": anchor_scores(tr, c)["ari"]}


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("data", nargs="?")
    p.add_argument("--rows", nargs="+", default=["anchors", "ceiling"], choices=list(ROWS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--runs", help="the recipe's run folders (OUT/runs) for the pair row")
    p.add_argument("--models", help="folder to save the trained networks in, and to load them from")
    p.add_argument("--log", default="dense_fcn_rows_17.jsonl")
    p.add_argument("--recipe-log", help="also write each row as a `real_recipe.py row` line (for confirm_row.py)")
    p.add_argument("--table")
    a = p.parse_args()
    if a.table:
        return table(a.table)
    torch.set_num_threads(2)
    yc, ru, tw = validation_sets(a.data)
    models = Path(a.models) if a.models else None
    with open(a.log, "a") as log:
        for row in a.rows:
            for seed in a.seeds:
                net = {"pair": "anchors", "pair_consist": "anchors_consist"}.get(row, row)
                model, secs = fcn_model(net, yc, seed, a.steps, models)
                window = None
                if row.startswith("pair"):
                    wm, wcfg = load_model(f"{a.runs}/ycor_default_s{seed}/model")
                    window = encoder_embed_fn(wm, wcfg)
                rec = score(row, DenseEmbed(model), yc, ru, tw, seed, window)
                rec.update(steps=a.steps, train_s=secs)
                if row.startswith("pair"):  # the network alone, which must reproduce its own row
                    alone = score(net, DenseEmbed(model), yc, ru, tw, seed)
                    rec["fcn_alone_val_ari"] = [alone["ycor_val_ari"], alone["rugd_val_ari"]]
                if row == "ceiling":
                    rec["predicted_val_ari"] = [predicted_ari(model, m) for m in (yc, ru)]
                print(json.dumps(rec), flush=True)
                log.write(json.dumps(rec) + "\n")
                log.flush()
                if a.recipe_log:
                    with open(a.recipe_log, "a") as out:
                        out.write(json.dumps({"row": row, "seed": seed, "scores": {"ours": {
                            "ycor": {"ari": rec["ycor_val_ari"]}, "rugd": {"ari": rec["rugd_val_ari"]}}}}) + "\n")
    return table(a.log)


if __name__ == "__main__":
    sys.exit(main())
