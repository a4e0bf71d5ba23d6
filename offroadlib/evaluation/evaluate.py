"""The one evaluation API: embed anchors, fit centres, score anchors, segment frames, score pixels.

Every scorer takes an :data:`EmbedFn` ``(image (H, W, 3) uint8, centers (N, 2) [x, y]) -> (N, D)``,
so the trained encoder (:func:`encoder_embed_fn`), the random-init encoder and the hand-made
features (:mod:`offroadlib.evaluation.baselines`) go through exactly the same K-means + argmax-cosine pipeline.
An embed function may carry ``fg_size`` (its window side, the segmentation window) and ``fit(images,
centers)`` (fitted on the training anchors before use, never on evaluation frames).

- :class:`AnchorSet` / :func:`embed_anchors`: the anchors of some frames of some manifests, embedded.
- :func:`train_centres`: K-means on the TRAINING anchors only.
- :func:`anchor_scores`: R (Rand index, the paper's anchor accuracy), ARI, NMI per frame and means.
- :func:`k_sweep`: anchor accuracy per K (paper Fig. 7).
- :func:`eval_frames`: the one rule for which frames are scored.
- :func:`segment_frames` / :func:`pixel_scores`: segmentation (exact, batched exact or distilled
  student) and Hungarian mIoU over all frames pooled, inside the segmented ROI, ignoring ``ignore_ids``.
- :func:`fitted_baselines` / :func:`score_models`: several models through one scoring loop.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from ..method.embed import AnchorSet, EmbedFn, EncoderEmbed, _as_list, embed_anchors, encoder_embed_fn, train_centres
from ..errors import fail
from ..data.manifest import Manifest
from ..data.records import Frame
from .pixel_eval import evaluate_segmentation, masks_of, pixel_scores, segment_frames
from ..data.splits import frames_of

__all__ = ["EmbedFn", "EncoderEmbed", "encoder_embed_fn", "AnchorSet", "embed_anchors", "train_centres",
           "anchor_scores", "evaluate_anchors", "k_sweep", "eval_frames", "segment_frames", "pixel_scores",
           "masks_of", "evaluate_segmentation", "fitted_baselines", "score_models", "embed_at_width",
           "scaled_stride"]

SCORE_KEYS = ("accuracy", "ari", "nmi", "n_frames")


def anchor_scores(anchors: AnchorSet, centres: np.ndarray) -> dict[str, Any]:
    """Assign ``anchors`` to ``centres (K, D)`` (argmax cosine) and score them per frame.

    Returns:
        :func:`~offroadlib.evaluation.metrics.per_frame_anchor_scores`'s dict (``accuracy``, ``ari``, ``nmi`` means,
        ``n_frames``, per-frame arrays) plus ``clusters (N,)``.
    """
    from ..method.cluster import assign
    from .metrics import per_frame_anchor_scores

    clusters, _, _ = assign(np.asarray(anchors.features, np.float32), centres)
    out = per_frame_anchor_scores(anchors.labels, np.asarray(clusters), anchors.frame_index)
    out["clusters"] = np.asarray(clusters)
    return out


def evaluate_anchors(embed_fn: EmbedFn, centres: np.ndarray, manifest: Manifest | Sequence[Manifest],
                     split: Optional[str] = "test") -> dict[str, Any]:
    """:func:`anchor_scores` of the anchors of ``manifest``'s ``split`` frames embedded by ``embed_fn``."""
    return anchor_scores(embed_anchors(embed_fn, manifest, split), centres)


def k_sweep(train_features: np.ndarray, sets: Mapping[str, AnchorSet], ks: Sequence[int], seed: int
            ) -> dict[str, list[float]]:
    """Anchor accuracy of each anchor set in ``sets`` for K-means (on ``train_features (N, D)``) with each
    k of ``ks`` (paper Fig. 7): ``{name: [accuracy per k]}``."""
    from ..method.cluster import fit_centres

    out: dict[str, list[float]] = {n: [] for n in sets}
    for k in ks:  # one K-means per k
        c = fit_centres(train_features, int(k), seed)
        for n, s in sets.items():
            out[n].append(anchor_scores(s, c)["accuracy"])
    return out


def eval_frames(m: Manifest, n: Optional[int] = None, split: Optional[str] = "test",
                drive: Optional[str] = None) -> list[Frame]:
    """The one rule for the frames to score: those of ``split`` (None: every frame, for a manifest that
    trained nothing), of ``drive`` when given (:func:`offroadlib.data.splits.frames_of`), ``n`` of them
    evenly spread over the drive. A manifest without ``split`` frames gives none: frames that
    trained the encoder, the clusters or the student are never scored (split user manifests first,
    :func:`offroadlib.data.splits.auto_split`)."""
    frames = frames_of(m, split, drive)
    if n is not None and len(frames) > n:
        frames = [frames[i] for i in np.linspace(0, len(frames) - 1, n).round().astype(int)]
    return frames


def fitted_baselines(cfg, m: Manifest | Sequence[Manifest], K: int, seed: int) -> dict[str, tuple[Any, np.ndarray]]:
    """The two baselines, each as ``(embed_fn, centres (K, D))`` fitted on ``m``'s training anchors:
    ``random_init`` (the same encoder, untrained) and ``handcrafted`` (Lab + LBP window statistics)."""
    from .baselines import handcrafted_embed_fn, random_encoder

    rnd = encoder_embed_fn(random_encoder(cfg, seed), cfg)
    hand = handcrafted_embed_fn(cfg.fg_size, cfg.bg_scale)
    out = {}
    for name, fn in (("random_init", rnd), ("handcrafted", hand)):
        out[name] = (fn, train_centres(fn, m, K, seed)[0])
    hand.fg_size = int(round(cfg.fg_size))
    return out


def score_models(models: Mapping[str, tuple[EmbedFn, np.ndarray]],
                 evals: Mapping[str, tuple[Manifest, Optional[str]]], K: int, *, n_seg: Optional[int] = 0,
                 stride: int | Mapping[str, int] = 6, path: str = "fast", seed: int = 0,
                 students: Optional[Mapping[str, Any]] = None, keep: bool = False,
                 train_width: Optional[int] = None) -> dict[str, dict[str, dict]]:
    """Score every model on every evaluation set: anchors, then pixels on up to ``n_seg`` frames.

    Args:
        models: ``{name: (embed_fn, centres (K, D))}`` (centres fitted on training anchors).
        evals: ``{set name: (manifest, split)}`` or ``(manifest, split, drive)`` (``same_drive`` /
            ``new_drive``, :mod:`offroadlib.data.splits`).
        n_seg: frames segmented per set (:func:`eval_frames` of ``split``); 0: no pixel scores; None: all.
        stride: one stride, or one per set name.
        students: ``{model name: distilled student}`` for the fast path.
        keep: also return ``per_frame`` anchor scores, ``segs``, ``frames`` and ``anchors`` (the
            :class:`AnchorSet` or None) per cell.
        train_width: image width the models were trained at: on a manifest of another width, clip,
            background and window scale with it (:func:`embed_at_width`); give ``stride`` per set, scaled too.

    Returns:
        ``{model: {set: {accuracy, ari, nmi, n_frames, miou, pixel_accuracy}}}`` (NaN scores for a set
        without anchors of ``split``, pixel scores NaN without masks or with ``n_seg == 0``).
    """
    out: dict[str, dict[str, dict]] = {}
    for name, (fn, centres) in models.items():
        out[name], fns = {}, {}
        # every set's anchors first, then the segmentations: the batched exact path converts the model
        # to channels-last in place, which moves later eager anchor embeddings by float rounding
        for ename, spec in evals.items():
            m, split, drive = (tuple(spec) + (None,))[:3]
            fns[ename] = fn_m = embed_at_width(fn, m.calibration.width, train_width)
            anchors = embed_anchors(fn_m, m, split, drive=drive) if frames_of(m, split, drive, True) else None
            full = anchor_scores(anchors, centres) if anchors is not None else None
            r: dict[str, Any] = ({k: v for k, v in full.items() if k in SCORE_KEYS} if full is not None else
                                 {"accuracy": math.nan, "ari": math.nan, "nmi": math.nan, "n_frames": 0})
            if keep:
                r.update(per_frame=full["per_frame"] if full is not None else [], anchors=anchors)
            out[name][ename] = r
        for ename, spec in evals.items():
            m, split, drive = (tuple(spec) + (None,))[:3]
            r = out[name][ename]
            frames = [] if n_seg == 0 else eval_frames(m, n_seg, split, drive)
            st = stride[ename] if isinstance(stride, Mapping) else stride
            segs = (segment_frames(fns[ename], m, frames, centres, st, path, student=(students or {}).get(name))
                    if frames else [])
            px = pixel_scores(segs, masks_of(m, frames), m.ignore_ids, n_pred=K, seed=seed)
            r.update(miou=px["miou"], pixel_accuracy=px["pixel_accuracy"])
            if keep:
                r.update(segs=segs, frames=frames)
    return out


def scaled_stride(stride: int, width: int, train_width: Optional[int]) -> int:
    """A stride of ``stride`` px at ``train_width`` for images ``width`` px wide (at least 1).

    Examples:
        >>> scaled_stride(6, 1920, 320), scaled_stride(6, 320, 320), scaled_stride(3, 100, 640)
        (36, 6, 1)
    """
    if train_width is None:
        return int(stride)
    return max(1, int(round(int(stride) * float(width) / float(train_width))))


def embed_at_width(fn: EmbedFn, width: int, train_width: Optional[int]) -> EmbedFn:
    """``fn`` with its clip (and so its background, a multiple of it) scaled from ``train_width`` to
    ``width`` px of image width, so a window covers the same share of every manifest's images; ``fn``
    itself when the widths agree or ``train_width`` is None. Encoders and hand-made features scale;
    other embed functions are returned as they are.

    Examples:
        >>> from offroadlib.evaluation.baselines import random_encoder
        >>> from offroadlib.config import TrainConfig
        >>> cfg = TrainConfig(fg_size=16, input_size=32, width=0.25, dim=8)
        >>> fn = encoder_embed_fn(random_encoder(cfg, seed=0), cfg)
        >>> embed_at_width(fn, 1920, 640).fg_size, embed_at_width(fn, 640, 640) is fn
        (48, True)
    """
    import copy
    import dataclasses

    if train_width is None or int(width) == int(train_width):
        return fn
    scale = float(width) / float(train_width)
    if isinstance(fn, EncoderEmbed):
        return EncoderEmbed(fn.model, dataclasses.replace(fn.cfg, fg_size=fn.cfg.fg_size * scale), fn.batch)
    if hasattr(fn, "bg_size") and hasattr(fn, "fit"):  # hand-made features: same statistics, larger windows
        out = copy.copy(fn)
        out.fg_size = int(round(fn.fg_size * scale))
        out.bg_size = None if fn.bg_size is None else int(round(fn.bg_size * scale))
        return out
    return fn
