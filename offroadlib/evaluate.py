"""Glue used by the notebooks: embed anchors, fit centres, score anchors and segmentations.

Every scorer takes an :data:`~offroadlib.segment.EmbedFn`, so the trained encoder
(:func:`encoder_embed_fn`), the random-init encoder and the hand-made features
(:mod:`offroadlib.baselines`) go through exactly the same K-means + argmax-cosine pipeline.
Centres are fitted on the anchors of the TRAINING frames; scores are computed on test frames.
Pixel scores: one confusion matrix over all evaluated frames, one Hungarian matching
(:func:`offroadlib.metrics.hungarian_scores`), inside the segmented ROI, ignoring ``ignore_ids``.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from .cluster import assign, fit_centres
from .errors import fail
from .manifest import Frame, Manifest
from .metrics import hungarian_scores, per_frame_anchor_scores
from .segment import EmbedFn, Roi, segment_exact

__all__ = ["EncoderEmbed", "encoder_embed_fn", "AnchorFeatures", "anchor_features", "train_centres",
           "evaluate_anchors", "evaluate_segmentation"]


class EncoderEmbed:
    """:data:`EmbedFn` of a trained (or random) encoder: ``(image (H, W, 3), centers (N, 2)) -> (N, D)``."""

    def __init__(self, model, cfg, batch: int = 4096) -> None:
        self.model, self.cfg, self.batch = model, cfg, int(batch)
        self.fg_size = int(round(cfg.fg_size))

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        from .embed import embed_boxes

        return embed_boxes(self.model, image, centers, self.cfg, self.batch)


def encoder_embed_fn(model, cfg, batch: int = 4096) -> EncoderEmbed:
    """Wrap a :class:`~offroadlib.encoder.PatchEncoder` and its ``TrainConfig`` as an :data:`EmbedFn`.

    Examples:
        >>> from offroadlib.baselines import random_encoder
        >>> from offroadlib.config import TrainConfig
        >>> cfg = TrainConfig(fg_size=8, input_size=32, width=0.25, dim=8)
        >>> fn = encoder_embed_fn(random_encoder(cfg, seed=0), cfg)
        >>> z = fn(np.zeros((40, 40, 3), np.uint8), np.array([[10.0, 10.0], [30.0, 20.0]]))
        >>> z.shape, fn.fg_size
        ((2, 8), 8)
    """
    return EncoderEmbed(model, cfg, batch)


@dataclass
class AnchorFeatures:
    """Anchors of some frames: ``features (N, D)``, ``labels (N,)``, ``frame_ids (N,)`` str,
    ``frame_index (N,)`` int, ``centers (N, 2)`` (AnchorSet-like)."""

    features: np.ndarray
    labels: np.ndarray
    frame_ids: np.ndarray
    frame_index: np.ndarray
    centers: np.ndarray


def anchor_features(embed_fn: EmbedFn, manifest: Manifest, split: Optional[str] = "train") -> AnchorFeatures:
    """Embed every anchor (at its box centre) of the annotated frames of ``split`` (None: all)."""
    from .patches import box_centers

    frames = manifest.frames_with_anchors(split)
    if not frames:
        raise fail(f"no annotated frames with split '{split}'", manifest.path)
    feats, labs, ids, idx, cens = [], [], [], [], []
    for k, f in enumerate(frames):  # one embed call per frame
        c = box_centers(f.anchor_boxes())
        feats.append(np.asarray(embed_fn(manifest.load_image(f), c), np.float32))
        labs.append(f.anchor_labels())
        ids.append(np.full(len(c), f.id))
        idx.append(np.full(len(c), k))
        cens.append(c)
    return AnchorFeatures(np.concatenate(feats), np.concatenate(labs), np.concatenate(ids).astype(str),
                          np.concatenate(idx), np.concatenate(cens))


def train_centres(embed_fn: EmbedFn, manifest: Manifest, k: int = 6, seed: int = 0, n_init: int = 10,
                  split: Optional[str] = "train") -> tuple[np.ndarray, AnchorFeatures]:
    """Fit K-means centres ``(K, D)`` on the anchors of the ``split`` frames; returns them and the anchors.

    An embed function with a ``fit(images, centers)`` method (the hand-made features) is fitted on
    the same training anchors first, so its standardisation never sees test data.
    """
    if hasattr(embed_fn, "fit"):
        from .patches import box_centers

        frames = manifest.frames_with_anchors(split)
        if not frames:
            raise fail(f"no annotated frames with split '{split}'", manifest.path)
        embed_fn.fit([manifest.load_image(f) for f in frames], [box_centers(f.anchor_boxes()) for f in frames])
    anchors = anchor_features(embed_fn, manifest, split)
    return fit_centres(anchors.features, k=k, seed=seed, n_init=n_init), anchors


def evaluate_anchors(source: Any, centres: np.ndarray, labels: Optional[np.ndarray] = None,
                     frame_index: Optional[np.ndarray] = None, *, manifest: Optional[Manifest] = None,
                     split: Optional[str] = "test") -> dict:
    """Anchor accuracy R (paper), ARI and NMI, per frame and averaged over frames.

    Args:
        source: an AnchorSet-like object (``features``, ``labels``, ``frame_index``), a feature
            array ``(N, D)`` (then give ``labels`` and ``frame_index``), or an :data:`EmbedFn`
            (then give ``manifest``; anchors of ``split`` frames are embedded).
        centres: ``(K, D)``.

    Returns:
        :func:`~offroadlib.metrics.per_frame_anchor_scores`'s dict plus ``clusters (N,)``.
    """
    if callable(source) and not isinstance(source, np.ndarray):
        if manifest is None:
            raise fail("evaluate_anchors with an embed function needs manifest=")
        source = anchor_features(source, manifest, split)
    if hasattr(source, "features"):
        feats, labels, frame_index = source.features, source.labels, source.frame_index
    else:
        feats = np.asarray(source)
        if labels is None or frame_index is None:
            raise fail("evaluate_anchors with a feature array needs labels= and frame_index=")
    clusters, _, _ = assign(np.asarray(feats, np.float32), centres)
    out = per_frame_anchor_scores(labels, clusters, frame_index)
    out["clusters"] = clusters
    return out


def evaluate_segmentation(embed_fn: EmbedFn, manifest: Manifest, frames: Optional[Sequence[Frame | str]],
                          centres: np.ndarray, roi: Roi = "bottom_half", stride: int = 3,
                          ignore_ids: Optional[Sequence[int]] = None, keep: bool = True,
                          batch: int = 2048, fg_size: Optional[int] = None) -> dict:
    """Segment frames with masks and score them against the ground truth (Hungarian, all frames pooled).

    Args:
        frames: frames or frame ids; None = every test frame with a mask (every frame with a mask
            when the manifest has no split).
        ignore_ids: class ids never scored (default ``manifest.ignore_ids``).
        keep: return the :class:`~offroadlib.segment.Segmentation` of every frame.

    Returns:
        dict ``accuracy, miou, per_class_iou, mapping, confusion, n_pixels`` (see
        :func:`~offroadlib.metrics.hungarian_scores`), ``seconds_per_frame``, ``n_frames``,
        ``frame_ids`` and ``segmentations`` (list, empty when ``keep`` is False).

    Raises:
        OffroadError: no frame with a mask to evaluate.
    """
    if frames is None:
        frames = [f for f in manifest.frames if f.mask and f.split == "test"] or \
                 [f for f in manifest.frames if f.mask and f.split is None]
    frames = [manifest.frame(f) if isinstance(f, str) else f for f in frames]
    no_mask = [f.id for f in frames if not f.mask]
    if no_mask:
        warnings.warn(f"{len(no_mask)} frame(s) without a mask not scored: {no_mask[:5]}", RuntimeWarning, stacklevel=2)
    frames = [f for f in frames if f.mask]
    if not frames:
        raise fail("no frame with a ground-truth mask to evaluate", manifest.path)
    ignore = list(manifest.ignore_ids if ignore_ids is None else ignore_ids)
    centres = np.asarray(centres, np.float32)
    preds, gts, segs, secs = [], [], [], []
    t0 = time.perf_counter()
    for f in frames:  # one segmentation per frame
        seg = segment_exact(embed_fn, manifest.load_image(f), centres, roi=roi, stride=stride, batch=batch,
                            fg_size=fg_size)
        preds.append(seg.labels)
        gts.append(manifest.load_mask(f))
        secs.append(seg.seconds)
        if keep:
            segs.append(seg)
    n_gt = max([c.id for c in manifest.classes or []] + [int(g.max()) for g in gts]) + 1
    n_gt = max(n_gt, max(ignore, default=-1) + 1)
    out = hungarian_scores(preds, gts, ignore_ids=ignore, n_pred=len(centres), n_gt=n_gt)
    out.update(seconds_per_frame=float(np.mean(secs)), seconds_total=time.perf_counter() - t0,
               n_frames=len(frames), frame_ids=[f.id for f in frames], segmentations=segs)
    return out
