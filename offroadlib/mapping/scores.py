"""Scoring a BEV semantic map against the manifest's ground-truth map (notebook 06, paper Sec. III-D).

Each map cell takes the majority true class of the ground-truth cells it covers (sub-sampled when
the map's cells are larger); cluster ids map to classes by identity, a given table, or one
Hungarian matching (:func:`hungarian_mapping`, through :func:`offroadlib.evaluation.metrics.hungarian_from_confusion`).
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from ..checks import check_shape
from .bev import BevGrid, SemanticMap

__all__ = ["score_map", "hungarian_mapping"]


def hungarian_mapping(pred: Any, true: Any, n_pred: Optional[int] = None, n_true: Optional[int] = None) -> dict:
    """``{pred id: true id}`` maximising agreement of paired labels ``(N,)``: the matching of
    :func:`offroadlib.evaluation.metrics.hungarian_from_confusion`, pairs that share at least one label."""
    from ..evaluation.metrics import hungarian_from_confusion

    a, b = np.asarray(pred, np.int64), np.asarray(true, np.int64)
    kp = int(n_pred or (a.max() + 1 if a.size else 1))
    kt = int(n_true or (b.max() + 1 if b.size else 1))
    conf = np.bincount(a * kt + b, minlength=kp * kt).reshape(kp, kt)
    return {r: c for r, c in hungarian_from_confusion(conf)["mapping"].items() if conf[r, c] > 0}


def _majority_truth(grid: BevGrid, truth: BevGrid, gt: np.ndarray, ignore: list) -> np.ndarray:
    """Majority true class ``(H * W,)`` of each map cell (-1 outside the truth or ignored)."""
    s = int(np.clip(np.ceil(grid.cell / truth.cell - 1e-9), 1, 4))
    off = (np.arange(s) + 0.5) / s * grid.cell
    corners = grid.centers().reshape(-1, 2) - grid.cell / 2
    sub = (corners[:, None, None, :] + np.stack(np.meshgrid(off, off, indexing="xy"), -1)[None]).reshape(-1, 2)
    flat, ok = truth.index(sub)
    cls = np.where(ok, gt.ravel()[flat], -1)
    cls[np.isin(cls, ignore)] = -1
    vals, inv = np.unique(cls, return_inverse=True)                     # compact ids (-1 first when present)
    cell = np.repeat(np.arange(grid.height * grid.width), s * s)
    votes = np.bincount(cell * len(vals) + inv.ravel(), minlength=grid.height * grid.width * len(vals))
    return vals[votes.reshape(-1, len(vals)).argmax(1)]                  # ties go to -1 (skipped) or the lower id


def score_map(semantic_map: SemanticMap, gt_map: Any, gt_meta: Any, mapping: Any = None,
              ignore_ids: Sequence[int] = ()) -> dict:
    """Compare a map with a ground-truth class map ``(Hg, Wg)`` (manifest ``ground_truth_map`` convention).

    Each voted cell takes the majority true class of ``s x s`` sample points spread over it, ``s`` =
    map cell / truth resolution (1..4); cells whose majority is outside the truth or an ``ignore_ids``
    class are skipped.

    Args:
        gt_meta: a ``GroundTruthMap`` or a dict with ``origin`` (x0, y0) and ``resolution``.
        mapping: None (label ids are class ids), ``"hungarian"`` (matched on these cells), a dict
            ``{label: class}`` or an array ``(n_labels,)``; unmapped labels count as wrong.

    Returns:
        dict ``accuracy``, ``n_cells``, ``conf_right``, ``conf_wrong`` (mean confidence; NaN when
        there is no such cell) and ``mapping`` (the dict used).
    """
    gt = np.asarray(gt_map).astype(np.int64)
    check_shape(gt, ("H", "W"), "gt_map")
    meta = gt_meta if isinstance(gt_meta, dict) else {"origin": gt_meta.origin, "resolution": gt_meta.resolution}
    res = float(meta["resolution"])
    truth = BevGrid((gt.shape[1] * res, gt.shape[0] * res), res, meta["origin"])
    lab, conf = semantic_map.label_map().ravel(), semantic_map.confidence().ravel()
    g = _majority_truth(semantic_map.grid, truth, gt, list(ignore_ids))
    use = (lab >= 0) & (g >= 0)
    lab, conf, g = lab[use], conf[use], g[use]
    if mapping is None:
        mp = {i: i for i in range(semantic_map.n_labels)}
    elif isinstance(mapping, str) and mapping == "hungarian":
        mp = hungarian_mapping(lab, g, semantic_map.n_labels, int(gt.max()) + 1)
    elif isinstance(mapping, dict):
        mp = {int(k): int(v) for k, v in mapping.items()}
    else:
        mp = {i: int(v) for i, v in enumerate(np.asarray(mapping).ravel())}
    lut = np.full(semantic_map.n_labels, -2, np.int64)
    for k, v in mp.items():
        if 0 <= k < semantic_map.n_labels:
            lut[k] = v
    right = lut[lab] == g
    nan = float("nan")
    return {"accuracy": float(right.mean()) if right.size else nan, "n_cells": int(right.size),
            "conf_right": float(conf[right].mean()) if right.any() else nan,
            "conf_wrong": float(conf[~right].mean()) if (~right).any() else nan, "mapping": mp}
