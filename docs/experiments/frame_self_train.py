"""Validation-only prototype: the whole-frame network retrained with the pair's own cluster labels on every training
frame (self-training across frames), beside the anchors' within-frame loss.

Why (nineteenth session). The within-frame loss ties nothing across frames: which cluster a surface lands in on an
unseen frame is left to K-means of features that were never asked to agree between frames, and the network fits its
12 annotated frames perfectly (training-frame ARI 0.99-1.0) while the validation groups stay near 0.53. The 60
unlabelled training frames are free. Here the trained pair (teacher) labels a grid of points on all 72 training
frames with its K = 6 training-anchor centres; the confident half of each cluster's points become pseudo-labels;
a new network (the library's init for the seed) is trained on both: the library's loss on 4 annotated frames a step
(``losses.frame_supcon`` within each frame, as ``frame_train.train_frame_net``), plus the cross-entropy of a cosine
classifier (K prototypes, tau 0.1) on the pseudo-labelled points of 4 frames drawn from all 72, the same crops and
mirroring, 600 steps. The student's frame network replaces the teacher's in the pair; K-means (K = 6) on the YCOR
training anchors; mean per-frame anchor ARI on YCOR's validation groups and RUGD's validation sequences. The window
half and every test frame are untouched. The window recipe's self-training (eighth session, windows retrained on
20 pseudo-anchors a frame with the within-frame loss) was worse; this differs in training the frame network, with
labels that hold across frames.

    PYTHONPATH=. .venv/bin/python docs/experiments/frame_self_train.py RUNS DATA OUT [SEED ...]

RUNS / DATA as in ``frame_tta.py`` (``runs/libpair/runs``, ``runs/libpair/data``). Rows in ``OUT/self_train.jsonl``
(the shape of ``real_recipe.py row``'s lines); ``frame_tta.py --table OUT`` prints them beside ``pair.jsonl`` when
that is copied there.

Rule (declared in this file's commit, before the row ran): the same as ``frame_tta.py``'s. Screening on seeds 0-2
against the library pair of the same seeds (``frame_tta_19/pair.jsonl``): a candidate gains at least +0.02 (mean of
the two validation ARIs, paired by seed) with every seed gaining. A candidate then runs on the fresh seeds 3-8
(``runs/libpair38/runs``) and passes if ``confirm_row.py`` says so against the pair on them (mean paired difference
>= 0.02, 95 % bootstrap interval above 0). Only then would it go into the library.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

GRID = 32        # px between pseudo-labelled points at the frame's own width (1024 px: 32 x 17 points)
KEEP = 0.5       # the confident share of each cluster's points kept as pseudo-labels (by top-2 cosine margin)
PER_FRAME = 256  # pseudo-labelled points drawn per frame per step
LAMBDA = 1.0     # weight of the cross-entropy beside the anchors' loss


def pseudo_labels(fn, centres, ycor):
    """``[(image, points (N, 2) px, labels (N,))]`` for every training frame: grid points assigned to the nearest
    centre by cosine, the ``KEEP`` most confident share of each cluster kept."""
    frames = [f for f in ycor.frames if f.split == "train"]
    out, margins, labels = [], [], []
    for f in frames:
        img = ycor.load_image(f)
        h, w = img.shape[:2]
        ys, xs = np.mgrid[GRID // 2:h:GRID, GRID // 2:w:GRID]
        pts = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float32)
        cos = fn(img, pts) @ centres.T / np.linalg.norm(centres, axis=1)
        top = np.sort(cos, 1)
        out.append((img, pts))
        labels.append(cos.argmax(1))
        margins.append(top[:, -1] - top[:, -2])
    lab, mar = np.concatenate(labels), np.concatenate(margins)
    thr = {k: np.quantile(mar[lab == k], 1 - KEEP) for k in np.unique(lab)}
    res = []
    for (img, pts), lb, mg in zip(out, labels, margins):
        keep = mg >= np.array([thr[k] for k in lb])
        res.append((img, pts[keep], lb[keep]))
    counts = np.bincount(np.concatenate([r[2] for r in res]), minlength=len(centres))
    return res, {"frames": len(res), "points": int(counts.sum()), "per_cluster": counts.tolist()}


def train_student(items, pseudo, cfg, seed, k):
    """The library's ``train_frame_net`` loop with a second batch of pseudo-labelled frames and their cross-entropy."""
    from offroadlib.method.frame_net import FrameNet, frame_input, sample_points
    from offroadlib.method.frame_train import augment_frames, crop_height
    from offroadlib.method.losses import frame_supcon

    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    images = [frame_input(img, cfg.work_width) for img, _, _ in items]
    size = images[0].shape[-2:]
    s = cfg.work_width / items[0][0].shape[1]
    boxes = [torch.as_tensor(np.asarray(b, np.float32)) * s for _, b, _ in items]
    labels = [torch.as_tensor(np.asarray(lab, np.int64)) for _, _, lab in items]
    p_images = [frame_input(img, cfg.work_width) for img, _, _ in pseudo]
    p_pts = [torch.as_tensor(p * s) for _, p, _ in pseudo]
    p_lab = [torch.as_tensor(np.asarray(lab, np.int64)) for _, _, lab in pseudo]
    out_hw = (crop_height(cfg, *size), int(cfg.crop_width))
    net = FrameNet(cfg)
    protos = torch.nn.Parameter(torch.randn(k, cfg.dim, generator=gen))
    opt = torch.optim.Adam([*net.parameters(), protos], lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    net.train()
    hist = []
    for _ in range(cfg.steps):
        pick = torch.randperm(len(items), generator=gen)[:cfg.batch_frames].tolist()
        pts, labs = [], []
        for i in pick:
            u = torch.rand(len(boxes[i]), cfg.points, 2, generator=gen) * 0.5 + 0.25
            pts.append((boxes[i][:, None, :2] + u * boxes[i][:, None, 2:]).reshape(-1, 2))
            labs.append(labels[i].repeat_interleave(cfg.points))
        ppick = torch.randperm(len(pseudo), generator=gen)[:cfg.batch_frames].tolist()
        for i in ppick:
            sel = torch.randperm(len(p_pts[i]), generator=gen)[:PER_FRAME]
            pts.append(p_pts[i][sel])
            labs.append(p_lab[i][sel])
        x = torch.cat([images[i] for i in pick] + [p_images[i] for i in ppick])
        x, kept, keep = augment_frames(gen, x, pts, cfg, out_hw)
        fmap = net(x)
        sup, ce = [], []
        for j in range(len(pick) + len(ppick)):
            lab = labs[j][keep[j]]
            if len(lab) < 2:
                continue
            z = sample_points(fmap[j:j + 1], kept[j], out_hw)
            if j < len(pick):
                if len(torch.unique(lab)) > 1:
                    sup.append(frame_supcon(z, lab, torch.zeros_like(lab), cfg.tau))
            else:
                ce.append(F.cross_entropy(z @ F.normalize(protos, dim=1).T / cfg.tau, lab))
        parts = ([torch.stack(sup).mean()] if sup else []) + ([LAMBDA * torch.stack(ce).mean()] if ce else [])
        if not parts:
            sched.step()
            continue
        loss = sum(parts)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        hist.append(float(loss.detach()))
    return net.eval(), {"loss_first": hist[0], "loss_last": float(np.mean(hist[-20:]))}


def rows(runs: Path, data: Path, out: Path, seeds) -> None:
    from frame_tta import FrameViews, Pair, window_halves

    from offroadlib.data.manifest import load_manifest
    from offroadlib.evaluation.evaluate import anchor_scores
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.embed import embed_anchors, train_centres
    from offroadlib.method.frame_net import frame_of

    ycor, rugd = (load_manifest(data / "grouped" / n / "manifest.yaml") for n in ("ycor", "rugd"))
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(2)
    for seed in seeds:
        t0 = time.perf_counter()
        model, cfg = load_model(runs / f"ycor_default_s{seed}" / "model")
        teacher = frame_of(model)
        windows = window_halves(model, cfg, ycor, rugd)
        tfn = Pair(windows["ycor"], FrameViews(teacher, (teacher.cfg.work_width,), False), 0.5)
        centres, _ = train_centres(tfn, ycor, 6, seed)
        pseudo, plog = pseudo_labels(tfn, centres, ycor)
        items = [(ycor.load_image(f), f.anchor_boxes(), f.anchor_labels()) for f in ycor.frames_with_anchors("train")]
        items = [it for it in items if len(np.unique(it[2])) >= 2]
        t1 = time.perf_counter()
        scfg = dataclasses.replace(teacher.cfg, steps=int(os.environ.get("SMOKE_STEPS", teacher.cfg.steps)))
        student, slog = train_student(items, pseudo, scfg, seed, len(centres))
        t2 = time.perf_counter()
        fns = {k: Pair(w, FrameViews(student, (student.cfg.work_width,), False), 0.5) for k, w in windows.items()}
        c2, _ = train_centres(fns["ycor"], ycor, 6, seed)
        sc = {}
        for name, m in (("ycor", ycor), ("rugd", rugd)):
            s = anchor_scores(embed_anchors(fns[name], m, "val"), c2)
            sc[name] = {"accuracy": s["accuracy"], "ari": s["ari"], "n_frames": s["n_frames"]}
        line = {"data": "ycor", "split": "val", "seed": seed, "variant": "self_train", "scores": {"ours": sc},
                "pseudo": plog, "train": slog, "label_s": t1 - t0, "train_s": t2 - t1}
        print(json.dumps(line), flush=True)
        with open(out / "self_train.jsonl", "a") as f:
            f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    rows(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), [int(s) for s in sys.argv[4:]] or [0, 1, 2])
