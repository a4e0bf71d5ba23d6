"""Segmenting evaluation frames and scoring pixels (part of the :mod:`offroadlib.evaluation.evaluate` API).

:func:`segment_frames` dispatches the three segmentation paths (exact sliding window, batched exact,
distilled student); :func:`pixel_scores` and :func:`evaluate_segmentation` score label maps against
ground-truth masks with one Hungarian matching over all frames pooled, inside the segmented ROI,
ignoring ``ignore_ids``. Import these from :mod:`offroadlib.evaluation.evaluate`.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from ..errors import fail
from ..data.manifest import Manifest
from ..data.records import Frame
from ..inference.segment import EmbedFn, Roi
from ..data.splits import frames_of

__all__ = ["segment_frames", "masks_of", "pixel_scores", "evaluate_segmentation"]


def segment_frames(embed_fn: EmbedFn, m: Manifest, frames: Sequence[Frame], centres: np.ndarray, stride: int,
                   path: str = "fast", roi: Roi = "bottom_half", student=None, fg_size: Optional[int] = None,
                   batch: int = 2048) -> list:
    """Segment ``frames`` of ``m`` with ``centres``; one :class:`~offroadlib.inference.segment.Segmentation` per frame.

    ``path="exact"``: :func:`~offroadlib.inference.segment.segment_exact` with ``embed_fn`` (one window per block).
    ``path="fast"``: with a distilled ``student``, :func:`offroadlib.inference.dense.segment_fast` (one pass per
    image); without one, for an encoder's embed function, the batched exact path
    :func:`offroadlib.inference.exact.exact_embed_fn` (same labels as exact, faster); other embed functions
    (hand-made features) always run exact; a model whose frame network alone is its embedding
    (:func:`~offroadlib.method.frame_net.frame_only`) takes the fast path without a student. ``fg_size`` (the
    window) defaults to ``embed_fn.fg_size`` (32).
    """
    from ..inference.segment import segment_exact

    if path not in ("fast", "exact"):
        raise fail(f"segmentation_path must be 'fast' or 'exact', got '{path}'")
    fg_size = int(fg_size if fg_size is not None else getattr(embed_fn, "fg_size", 32))
    from ..method.frame_net import fast_path_ready, frame_of

    frame = frame_of(getattr(embed_fn, "model", None))  # a pair model's frame network joins the student's windows
    dense = path == "fast" and fast_path_ready(student, frame)  # the frame network alone needs no student
    fn = embed_fn
    if path == "fast" and not dense and hasattr(embed_fn, "model"):
        from ..inference.exact import exact_embed_fn

        fn = exact_embed_fn(embed_fn.model, embed_fn.cfg)
    out = []
    for f in frames:  # one segmentation per frame
        img = m.load_image(f)
        if dense:
            from ..inference.dense import segment_fast

            out.append(segment_fast(student, img, centres, roi=roi, stride=stride, fg_size=fg_size, frame=frame))
        else:
            out.append(segment_exact(fn, img, centres, roi=roi, stride=stride, fg_size=fg_size, batch=batch))
    return out


def masks_of(m: Manifest, frames: Sequence[Frame]) -> list[Optional[np.ndarray]]:
    """Ground-truth masks ``(H, W) int32`` of ``frames`` (None for a frame without one)."""
    return [m.load_mask(f) if f.mask else None for f in frames]


def pixel_scores(segs: Sequence, masks: Sequence[Optional[np.ndarray]], ignore_ids: Sequence[int] = (),
                 n_pred: Optional[int] = None, max_pixels: int = 200_000, seed: int = 0) -> dict[str, float]:
    """Hungarian mIoU and pixel accuracy (one matching over all frames), ARI and NMI of segmented pixels
    (``max_pixels`` drawn with ``seed``). All NaN when a frame has no mask (``masks`` entry None)."""
    from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

    from .metrics import hungarian_scores

    if not segs or any(g is None for g in masks):
        return {"miou": math.nan, "pixel_accuracy": math.nan, "ari": math.nan, "nmi": math.nan}
    preds = [np.asarray(s.labels) for s in segs]
    valid = [np.asarray(s.valid) & ~np.isin(g, list(ignore_ids)) for s, g in zip(segs, masks)]
    h = hungarian_scores(preds, list(masks), ignore_ids=ignore_ids, valid=valid, n_pred=n_pred)
    p = np.concatenate([a[v] for a, v in zip(preds, valid)])
    g = np.concatenate([np.asarray(b)[v] for b, v in zip(masks, valid)])
    if p.size > max_pixels:
        pick = np.random.default_rng(seed).choice(p.size, max_pixels, replace=False)
        p, g = p[pick], g[pick]
    return {"miou": float(h["miou"]), "pixel_accuracy": float(h["accuracy"]),
            "ari": float(adjusted_rand_score(g, p)) if p.size else math.nan,
            "nmi": float(normalized_mutual_info_score(g, p)) if p.size else math.nan}


def evaluate_segmentation(embed_fn: EmbedFn, manifest: Manifest, frames: Optional[Sequence[Frame | str]],
                          centres: np.ndarray, roi: Roi = "bottom_half", stride: int = 3,
                          ignore_ids: Optional[Sequence[int]] = None, keep: bool = True,
                          batch: int = 2048, fg_size: Optional[int] = None) -> dict:
    """Segment frames with masks (exact sliding window) and score them against the ground truth
    (Hungarian, all frames pooled).

    Args:
        frames: frames or frame ids; None = the test frames with a mask.
        ignore_ids: class ids never scored (default ``manifest.ignore_ids``).
        keep: return the :class:`~offroadlib.inference.segment.Segmentation` of every frame.

    Returns:
        dict ``accuracy, miou, per_class_iou, mapping, confusion, n_pixels`` (see
        :func:`~offroadlib.evaluation.metrics.hungarian_scores`), ``seconds_per_frame``, ``n_frames``,
        ``frame_ids`` and ``segmentations`` (list, empty when ``keep`` is False).

    Raises:
        OffroadError: no frame with a mask to evaluate.
    """
    import time
    import warnings

    from .metrics import hungarian_scores

    frames = [f for f in frames_of(manifest, "test") if f.mask] if frames is None else \
        [manifest.frame(f) if isinstance(f, str) else f for f in frames]
    no_mask = [f.id for f in frames if not f.mask]
    if no_mask:
        warnings.warn(f"{len(no_mask)} frame(s) without a mask not scored: {no_mask[:5]}", RuntimeWarning, stacklevel=2)
    frames = [f for f in frames if f.mask]
    if not frames:
        raise fail("no frame with a ground-truth mask to evaluate", manifest.path)
    ignore = list(manifest.ignore_ids if ignore_ids is None else ignore_ids)
    t0 = time.perf_counter()
    segs = segment_frames(embed_fn, manifest, frames, np.asarray(centres, np.float32), stride, "exact", roi,
                          fg_size=fg_size, batch=batch)
    gts = masks_of(manifest, frames)
    n_gt = max([c.id for c in manifest.classes or []] + [int(g.max()) for g in gts]) + 1
    n_gt = max(n_gt, max(ignore, default=-1) + 1)
    out = hungarian_scores([s.labels for s in segs], gts, ignore_ids=ignore, n_pred=len(centres), n_gt=n_gt)
    out.update(seconds_per_frame=float(np.mean([s.seconds for s in segs])), seconds_total=time.perf_counter() - t0,
               n_frames=len(frames), frame_ids=[f.id for f in frames], segmentations=segs if keep else [])
    return out
