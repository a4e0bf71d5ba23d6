"""Scores: the paper's anchor accuracy R, ARI / NMI on anchors, and Hungarian pixel scores.

* Anchor accuracy R (paper, Sec. IV): on a frame with N anchors, over the N(N-1) ordered pairs
  i != j, a pair is correct when (same label and same cluster) or (different label and different
  cluster). It is the Rand index, computed here from a contingency table (no O(N^2) pair loop);
  it equals ``sklearn.metrics.rand_score``. Anchor labels mean something only within a frame, so
  scores are computed per frame and averaged over frames.
* Pixel scores against a ground-truth class mask (not in the paper, which has no pixel truth):
  one confusion matrix (clusters x classes) summed over ALL evaluated frames first, then ONE
  Hungarian matching of clusters to classes (``scipy.optimize.linear_sum_assignment``, maximising
  the matched pixels) for the whole set. With K clusters and C classes the matching is
  rectangular: pixels of an unmatched cluster count as wrong, a class with no cluster has IoU 0.
  mIoU is the mean over the classes present in the ground truth of the evaluated region.
"""
from __future__ import annotations

from typing import Iterable, Optional, Sequence

import numpy as np

from ..errors import fail

__all__ = ["contingency", "anchor_accuracy", "per_frame_anchor_scores", "confusion",
           "hungarian_from_confusion", "hungarian_scores"]


def contingency(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Contingency table ``(n_a_values, n_b_values)`` int64 of two label vectors ``(N,)``."""
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    if a.shape != b.shape:
        raise fail(f"labels and clusters differ in length: {a.shape[0]} vs {b.shape[0]}")
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    na, nb = (int(ia.max()) + 1, int(ib.max()) + 1) if a.size else (0, 0)
    return np.bincount(ia * nb + ib, minlength=na * nb).reshape(na, nb).astype(np.int64)


def anchor_accuracy(labels: np.ndarray, clusters: np.ndarray) -> float:
    """Paper's anchor accuracy R of one frame = Rand index of ``clusters`` vs ``labels`` (both ``(N,)``).

    With ``n_ij`` the contingency table, ``a_i``/``b_j`` its row/column sums and ``P(x) = x(x-1)``
    the ordered pairs: correct = N(N-1) - sum P(a_i) - sum P(b_j) + 2 sum P(n_ij).
    Fewer than two anchors: 1.0 (as ``sklearn.metrics.rand_score``).

    Examples:
        >>> anchor_accuracy([0, 0, 1, 1], [5, 5, 7, 7])
        1.0
        >>> round(anchor_accuracy([0, 0, 1, 1], [0, 1, 0, 1]), 4)  # 4 of 12 ordered pairs correct
        0.3333
    """
    t = contingency(labels, clusters)
    n = int(t.sum())
    if n < 2:
        return 1.0
    pairs = lambda x: (x * (x - 1)).sum()  # noqa: E731  ordered pairs within each group
    correct = n * (n - 1) - pairs(t.sum(1)) - pairs(t.sum(0)) + 2 * pairs(t)
    return float(correct / (n * (n - 1)))


def per_frame_anchor_scores(labels: np.ndarray, clusters: np.ndarray, frame_index: np.ndarray) -> dict:
    """Anchor scores per frame and their means over frames.

    Args:
        labels: ``(N,)`` anchor label ids (meaningful within a frame only).
        clusters: ``(N,)`` assigned cluster ids.
        frame_index: ``(N,)`` the frame each anchor belongs to (any hashable ids).

    Returns:
        dict with ``accuracy`` (mean R), ``ari`` (mean adjusted Rand index), ``nmi`` (mean NMI),
        ``n_frames`` (frames scored) and ``per_frame``: a list of dicts ``frame, n, accuracy, ari,
        nmi``. Frames with fewer than two anchors are left out (no pair to score). Means are NaN
        when no frame is scored.
    """
    from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

    labels, clusters, fi = (np.asarray(v).ravel() for v in (labels, clusters, frame_index))
    if not (labels.shape == clusters.shape == fi.shape):
        raise fail(f"labels, clusters, frame_index lengths differ: {labels.size}, {clusters.size}, {fi.size}")
    frames, inv = np.unique(fi, return_inverse=True)
    order = np.argsort(inv, kind="stable")
    bounds = np.searchsorted(inv[order], np.arange(len(frames) + 1))
    rows = []
    for j, fr in enumerate(frames):  # one iteration per frame, not per anchor
        sel = order[bounds[j]:bounds[j + 1]]
        if sel.size < 2:
            continue
        lab, clu = labels[sel], clusters[sel]
        rows.append({"frame": fr.item() if hasattr(fr, "item") else fr, "n": int(sel.size),
                     "accuracy": anchor_accuracy(lab, clu),
                     "ari": float(adjusted_rand_score(lab, clu)),
                     "nmi": float(normalized_mutual_info_score(lab, clu))})
    mean = lambda k: float(np.mean([r[k] for r in rows])) if rows else float("nan")  # noqa: E731
    return {"accuracy": mean("accuracy"), "ari": mean("ari"), "nmi": mean("nmi"),
            "n_frames": len(rows), "per_frame": rows}


def _as_list(x) -> list[np.ndarray]:
    if isinstance(x, np.ndarray):
        return [x]
    return [np.asarray(v) for v in x]


def confusion(pred, gt, n_pred: int, n_gt: int, ignore: Iterable[int] = (), valid=None) -> np.ndarray:
    """Confusion matrix ``(n_pred, n_gt)`` int64: rows = cluster ids, columns = class ids.

    Args:
        pred: ``(H, W)`` cluster labels (``-1`` = not segmented) or a list of such maps.
        gt: ``(H, W)`` class ids, or a list matching ``pred``.
        n_pred, n_gt: numbers of clusters and of classes (ids ``0..n-1``).
        ignore: class ids never counted (void, sky, ...).
        valid: optional ``(H, W)`` bool (or list) restricting the evaluated region.

    Pixels with ``pred < 0``, an ignored class, or ``valid`` False are not counted.

    Raises:
        OffroadError: shapes differ, or ids outside ``0..n_pred-1`` / ``0..n_gt-1`` (after ignoring).

    Examples:
        >>> confusion(np.array([[0, 1], [1, -1]]), np.array([[2, 0], [0, 0]]), 2, 3).tolist()
        [[0, 0, 1], [2, 0, 0]]
    """
    preds, gts = _as_list(pred), _as_list(gt)
    valids = [None] * len(preds) if valid is None else _as_list(valid)
    if not (len(preds) == len(gts) == len(valids)):
        raise fail(f"got {len(preds)} predictions, {len(gts)} masks, {len(valids)} valid maps")
    ign = np.asarray(sorted(set(int(i) for i in ignore)), dtype=np.int64)
    total = np.zeros(n_pred * n_gt, dtype=np.int64)
    for i, (p, g, v) in enumerate(zip(preds, gts, valids)):  # one iteration per frame
        if p.shape != g.shape or (v is not None and v.shape != p.shape):
            raise fail(f"frame {i}: prediction {p.shape}, mask {g.shape}"
                       + (f", valid {v.shape}" if v is not None else "") + " differ in shape")
        p, g = p.ravel().astype(np.int64), g.ravel().astype(np.int64)
        keep = (p >= 0) & ~np.isin(g, ign)
        if v is not None:
            keep &= np.asarray(v, dtype=bool).ravel()
        p, g = p[keep], g[keep]
        if p.size and (p.max() >= n_pred):
            raise fail(f"frame {i}: cluster id {int(p.max())} >= n_pred = {n_pred}")
        if g.size and (g.min() < 0 or g.max() >= n_gt):
            raise fail(f"frame {i}: class id {int(g.min() if g.min() < 0 else g.max())} outside 0..{n_gt - 1}")
        total += np.bincount(p * n_gt + g, minlength=n_pred * n_gt)
    return total.reshape(n_pred, n_gt)


def hungarian_from_confusion(conf: np.ndarray, class_ids: Optional[Sequence[int]] = None) -> dict:
    """Hungarian-matched accuracy and mIoU from a confusion matrix ``(K, C)`` (clusters x classes).

    Returns:
        dict ``accuracy`` (matched pixels / counted pixels), ``miou`` (mean IoU over classes with
        ground-truth pixels), ``per_class_iou`` {class id: IoU} for those classes, ``mapping``
        {cluster: class} for clusters matched to a class present in the ground truth (a cluster
        left to an absent class is unmatched), ``n_pixels``. NaN scores when nothing is counted.

    Examples:
        >>> r = hungarian_from_confusion(np.array([[0, 10], [8, 2]]))
        >>> r["mapping"], r["accuracy"], round(r["miou"], 4)
        ({0: 1, 1: 0}, 0.9, 0.8167)
    """
    from scipy.optimize import linear_sum_assignment

    conf = np.asarray(conf, dtype=np.int64)
    if conf.ndim != 2:
        raise fail(f"confusion must be (K, C), got shape {conf.shape}")
    ids = list(range(conf.shape[1])) if class_ids is None else [int(c) for c in class_ids]
    n = int(conf.sum())
    rows, cols = linear_sum_assignment(conf, maximize=True)
    matched = conf[rows, cols]
    gt_count, pred_count = conf.sum(0), conf.sum(1)
    tp = np.zeros(conf.shape[1], np.int64)
    fp = np.zeros(conf.shape[1], np.int64)
    tp[cols] = matched
    fp[cols] = pred_count[rows] - matched
    union = gt_count + fp  # = TP + FN + FP; unmatched classes: TP = 0, IoU = 0
    present = gt_count > 0
    iou = np.where(union > 0, tp / np.maximum(union, 1), 0.0)
    per_class = {ids[c]: float(iou[c]) for c in np.flatnonzero(present)}
    return {"accuracy": float(matched.sum() / n) if n else float("nan"),
            "miou": float(iou[present].mean()) if present.any() else float("nan"),
            "per_class_iou": per_class,
            "mapping": {int(r): ids[c] for r, c in zip(rows, cols) if gt_count[c] > 0},
            "n_pixels": n}


def hungarian_scores(pred, gt, ignore_ids: Iterable[int] = (), valid=None,
                     n_pred: Optional[int] = None, n_gt: Optional[int] = None) -> dict:
    """Pixel accuracy and mIoU of cluster maps against class masks, one matching for all frames.

    Args:
        pred: ``(H, W)`` int cluster map (``-1`` = not segmented) or a list of maps (many frames).
        gt: ``(H, W)`` int class mask or a list matching ``pred``.
        ignore_ids: class ids never scored.
        valid: optional ``(H, W)`` bool map (or list) of the evaluated region.
        n_pred, n_gt: numbers of clusters / classes (default: max id + 1 seen).

    Returns:
        :func:`hungarian_from_confusion`'s dict plus ``confusion`` ``(K, C)``.

    Examples:
        >>> p = np.array([[0, 0, 1, 1]]); g = np.array([[3, 3, 5, 5]])
        >>> r = hungarian_scores(p, g)
        >>> r["accuracy"], r["miou"], r["mapping"]
        (1.0, 1.0, {0: 3, 1: 5})
    """
    preds, gts = _as_list(pred), _as_list(gt)
    ign = set(int(i) for i in ignore_ids)
    if n_pred is None:
        n_pred = max([int(p.max()) + 1 for p in preds if p.size] + [1])
    if n_gt is None:
        kept = [g[~np.isin(g, list(ign))] for g in gts]
        n_gt = max([int(k.max()) + 1 for k in kept if k.size] + [1])
    conf = confusion(preds, gts, n_pred, n_gt, ign, valid)
    out = hungarian_from_confusion(conf)
    out["confusion"] = conf
    return out
