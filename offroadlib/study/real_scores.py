"""Scores of the real-frames recipe through the one evaluation API (:mod:`offroadlib.evaluate`).

Per model (the recipe's trained encoder, the random-init encoder of the same architecture, the
hand-made Lab + LBP features): K-means centres on the TRAINING anchors of the training manifest,
then on the frames of an evaluation split, anchor R / ARI / NMI (mean per frame) and Hungarian pixel
mIoU / accuracy on the grouped masks, without and with superpixel refinement (:mod:`offroadlib.refine`).
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from ..manifest import Manifest

__all__ = ["model_fns", "score_split"]


def model_fns(model, cfg, seed: int, baselines: bool = True) -> dict[str, Any]:
    """``{name: embed_fn}``: ``ours`` (``model``), and with ``baselines`` ``random_init`` and ``handcrafted``."""
    from ..baselines import handcrafted_embed_fn, random_init_embed_fn
    from ..evaluate import encoder_embed_fn

    out = {"ours": encoder_embed_fn(model, cfg)}
    if baselines:
        out["random_init"] = random_init_embed_fn(cfg, seed)
        out["handcrafted"] = handcrafted_embed_fn(cfg.fg_size, cfg.bg_scale)
    return out


def score_split(fns: dict[str, Any], train: Manifest, evals: dict[str, tuple[Manifest, str]], K: int, seed: int,
                pixels: bool = True, stride_1920: int = 24, superpixel: str = "slic") -> dict[str, dict]:
    """``{model: {eval name: {accuracy, ari, nmi, n_frames, miou, pixel_accuracy, miou_sp, pixel_accuracy_sp}}}``.

    Args:
        train: manifest whose ``train`` anchors fit the centres.
        evals: ``{name: (manifest, split)}``; its annotated frames of ``split`` are scored.
        pixels: also segment the frames (bottom half, stride ``stride_1920`` at 1920 px width).
    """
    from ..evaluate import evaluate_anchors, evaluate_segmentation, train_centres
    from ..metrics import hungarian_scores
    from ..refine import refine_labels

    out: dict[str, dict] = {}
    for name, fn in fns.items():
        centres, _ = train_centres(fn, train, k=K, seed=seed, split="train")
        out[name] = {}
        for ename, (m, split) in evals.items():
            frames = m.frames_with_anchors(split)
            if not frames:
                continue
            r = evaluate_anchors(fn, centres, manifest=m, split=split)
            row = {k: r[k] for k in ("accuracy", "ari", "nmi", "n_frames")}
            if pixels:
                stride = max(1, int(round(stride_1920 * m.calibration.width / 1920)))
                seg = evaluate_segmentation(fn, m, [f for f in frames if f.mask], centres, stride=stride)
                row.update(miou=seg["miou"], pixel_accuracy=seg["accuracy"])
                gts = [m.load_mask(m.frame(i)) for i in seg["frame_ids"]]
                ref = [refine_labels(m.load_image(m.frame(i)), s.labels, superpixel)
                       for i, s in zip(seg["frame_ids"], seg["segmentations"])]
                n_gt = max([c.id for c in m.classes or []] + [int(g[g < 255].max(initial=0)) for g in gts]) + 1
                sp = hungarian_scores(ref, gts, ignore_ids=m.ignore_ids, n_pred=K,
                                      n_gt=max(n_gt, max(m.ignore_ids, default=-1) + 1))
                row.update(miou_sp=sp["miou"], pixel_accuracy_sp=sp["accuracy"])
            out[name][ename] = row
    return out


def summarise(rows: list[dict[str, dict]]) -> dict[str, dict[str, dict[str, tuple[float, float, int]]]]:
    """Seeds -> ``{model: {eval: {metric: (mean, spread = max - min, n)}}}``."""
    res: dict[str, Any] = {}
    for r in rows:
        for mo, d in r.items():
            for e, mets in d.items():
                for k, v in mets.items():
                    res.setdefault(mo, {}).setdefault(e, {}).setdefault(k, []).append(float(v))
    return {mo: {e: {k: (float(np.mean(v)), float(np.max(v) - np.min(v)) if v else math.nan, len(v))
                     for k, v in d.items()} for e, d in es.items()} for mo, es in res.items()}
