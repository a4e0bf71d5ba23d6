"""Scores of the real-frames recipe through the one evaluation API (:mod:`offroadlib.evaluation.evaluate`).

Per model (the recipe's trained encoder, the random-init encoder of the same architecture, the
hand-made Lab + LBP features): K-means centres on the TRAINING anchors of the training manifest,
then on the frames of an evaluation split, anchor R / ARI / NMI (mean per frame) and Hungarian pixel
mIoU / accuracy on the grouped masks, without and with superpixel refinement (:mod:`offroadlib.inference.refine`).
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from ..data.manifest import Manifest

__all__ = ["model_fns", "score_split"]


def model_fns(model, cfg, seed: int, train: Manifest, K: int, baselines: bool = True) -> dict[str, tuple[Any, Any]]:
    """``{name: (embed_fn, centres (K, D))}``, centres on ``train``'s training anchors: ``ours`` (``model``),
    and with ``baselines`` ``random_init`` and ``handcrafted`` (:func:`offroadlib.evaluation.evaluate.fitted_baselines`)."""
    from ..evaluation.evaluate import encoder_embed_fn, fitted_baselines, train_centres

    fn = encoder_embed_fn(model, cfg)
    out = {"ours": (fn, train_centres(fn, train, K, seed)[0])}
    if baselines:
        out.update(fitted_baselines(cfg, train, K, seed))
    return out


def score_split(models: dict[str, tuple[Any, Any]], evals: dict[str, tuple[Manifest, str]], K: int, seed: int,
                pixels: bool = True, stride_1920: int = 24, superpixel: str = "slic",
                train_width: Optional[int] = None) -> dict[str, dict]:
    """``{model: {eval name: {accuracy, ari, nmi, n_frames, miou, pixel_accuracy, miou_sp, pixel_accuracy_sp}}}``
    through :func:`offroadlib.evaluation.evaluate.score_models` (exact sliding window on the bottom half, stride
    ``stride_1920`` at 1920 px width), then the same segmentations refined by superpixels and rescored."""
    from ..evaluation.evaluate import score_models
    from ..evaluation.pixel_eval import masks_of, pixel_scores
    from ..inference.refine import refine_segmentations

    strides = {e: max(1, int(round(stride_1920 * m.calibration.width / 1920))) for e, (m, _) in evals.items()}
    res = score_models(models, evals, K, n_seg=None if pixels else 0, stride=strides, path="exact", seed=seed,
                       keep=True, train_width=train_width)
    out: dict[str, dict] = {}
    for name, sets in res.items():
        out[name] = {}
        for e, r in sets.items():
            row = {k: r[k] for k in ("accuracy", "ari", "nmi", "n_frames", "miou", "pixel_accuracy") if k in r}
            if pixels and r.get("segs"):
                m = evals[e][0]
                ref = refine_segmentations([m.load_image(f) for f in r["frames"]], r["segs"], superpixel)
                sp = pixel_scores(ref, masks_of(m, r["frames"]), m.ignore_ids, n_pred=K, seed=seed)
                row.update(miou_sp=sp["miou"], pixel_accuracy_sp=sp["pixel_accuracy"])
            out[name][e] = row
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
