"""Superpixel refinement of a segmentation: every superpixel takes the majority label of its pixels.

Sliding-window labels are blocky (one label per stride block) and blur along region borders. Real
region borders follow colour edges, which superpixels (scikit-image SLIC or Felzenszwalb) find.
Refinement: one superpixel map per image, then for each superpixel the most frequent label among
its segmented pixels (one ``np.bincount`` over ``superpixel * K + label``), written back to those
pixels. Pixels outside the region of interest (``-1``) stay ``-1``.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from ..checks import check_shape
from ..errors import OffroadError
from ..superpixels import METHODS, superpixels  # one implementation, shared with training (re-exported)

__all__ = ["METHODS", "superpixels", "majority_vote", "refine_labels", "refine_segmentations"]

def majority_vote(labels: np.ndarray, segments: np.ndarray, n_labels: Optional[int] = None) -> np.ndarray:
    """Majority label per superpixel, written back: ``labels`` ``(H, W)`` int (``-1`` = not segmented),
    ``segments`` ``(H, W)`` int superpixel ids -> ``(H, W)`` int64.

    A superpixel without any segmented pixel keeps its ``-1``; ties go to the smaller label.

    Examples:
        >>> lab = np.array([[0, 0, 1], [1, 1, -1]])
        >>> seg = np.array([[0, 0, 0], [1, 1, 1]])
        >>> majority_vote(lab, seg).tolist()
        [[0, 0, 0], [1, 1, -1]]
    """
    lab = np.asarray(labels, np.int64)
    seg = np.asarray(segments, np.int64)
    if lab.shape != seg.shape or lab.ndim != 2:
        raise OffroadError(f"labels and segments must be one (H, W) shape, got {lab.shape} and {seg.shape}")
    if seg.size and seg.min() < 0:
        raise OffroadError("superpixel ids must be >= 0")
    k = int(n_labels if n_labels is not None else max(int(lab.max(initial=-1)) + 1, 1))
    s = int(seg.max(initial=0)) + 1
    valid = lab >= 0
    votes = np.bincount(seg[valid] * k + lab[valid], minlength=s * k).reshape(s, k)  # (S, K)
    winner = votes.argmax(1)
    out = np.where(valid, winner[seg], -1)
    return out.astype(np.int64)


def refine_labels(image: np.ndarray, labels: np.ndarray, method: str = "slic", n_segments: Optional[int] = None,
                  **kw) -> np.ndarray:
    """Superpixel-refined labels ``(H, W)`` int64 of one image ``(H, W, 3)`` and its segmentation ``(H, W)``.

    ``n_segments`` defaults to one superpixel per 32 x 32 pixels.
    """
    check_shape(image, ("H", "W", 3), "image")
    if labels.shape != image.shape[:2]:
        raise OffroadError(f"labels {labels.shape} do not match the image {image.shape[:2]}")
    n = n_segments if n_segments is not None else max(16, image.shape[0] * image.shape[1] // 1024)
    return majority_vote(labels, superpixels(image, method, n_segments=n, **kw))


def refine_segmentations(images: Sequence[np.ndarray], segs: Sequence, method: str = "slic") -> list:
    """Copies of ``segs`` (:class:`~offroadlib.inference.segment.Segmentation`, one per image ``(H, W, 3)``)
    whose ``labels`` are refined by :func:`refine_labels`; every other field (``valid``, scores) is kept."""
    import dataclasses

    if len(images) != len(segs):
        raise OffroadError(f"{len(images)} images but {len(segs)} segmentations")
    return [dataclasses.replace(s, labels=refine_labels(im, s.labels, method)) for im, s in zip(images, segs)]
