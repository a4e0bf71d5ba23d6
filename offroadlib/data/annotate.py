"""Simulated annotator: anchor boxes placed on a ground-truth class mask the way a person clicks them.

The authors' tool records a click as a box of the foreground patch size centred on it (64 px at
1920 wide in the paper; here 32 px at 640 wide by default, i.e. 96 px at 1920). The simulated annotator clicks only where one class (or one group of
classes) covers at least ``purity`` of the box and no ignored pixel (sky), spreads its clicks over the
visible classes (at least two per class where there is room, the rest weighted by the square root of each
class's pure area), avoids heavy overlap between the boxes of one frame, prefers the bottom half of the
image, and labels the anchors with a fresh random permutation of the classes it clicked, so that a label
means nothing across frames.
Purity is computed for every box position at once from integral images (one per class).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..checks import check_shape

__all__ = ["simulate_anchors", "box_purity"]


def box_purity(onehot: np.ndarray, box: int) -> np.ndarray:
    """Fraction of each ``box x box`` window covered by each channel.

    Args:
        onehot: ``(G, H, W)`` bool/0-1 indicator per group.
        box: window side in pixels.

    Returns:
        ``(G, H - box + 1, W - box + 1)`` float32; entry ``[g, y, x]`` is the share of group g in the
        window whose top-left pixel is (x, y).

    Examples:
        >>> m = np.zeros((1, 4, 4)); m[0, :2, :2] = 1
        >>> box_purity(m, 2)[0]
        array([[1.  , 0.5 , 0.  ],
               [0.5 , 0.25, 0.  ],
               [0.  , 0.  , 0.  ]], dtype=float32)
    """
    g, h, w = onehot.shape
    ii = np.zeros((g, h + 1, w + 1), np.int64)
    ii[:, 1:, 1:] = np.cumsum(np.cumsum(onehot.astype(np.int64), axis=1), axis=2)
    s = ii[:, box:, box:] - ii[:, :-box, box:] - ii[:, box:, :-box] + ii[:, :-box, :-box]
    return (s / float(box * box)).astype(np.float32)


def simulate_anchors(mask: np.ndarray, n: int = 20, box_size: int = 32, purity: float = 0.9,
                     rng: np.random.Generator | int = 0, ignore_ids: Sequence[int] = (),
                     groups: Mapping[int, int] | None = None, region: tuple[int, int, int, int] | None = None,
                     min_per_class: int = 2, bottom_weight: float = 3.0, max_overlap: float = 0.25,
                     max_ignored: float = 0.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Simulate one frame's anchor clicks on a class mask.

    Args:
        mask: ``(H, W)`` int class ids.
        n: number of anchors wanted (fewer when the frame has too few pure, non-overlapping positions).
        box_size: box side in pixels (the foreground patch size).
        purity: minimum share of the box covered by its (grouped) class.
        rng: generator or seed.
        ignore_ids: class ids never annotated (sky, void): boxes avoid them (see ``max_ignored``).
        groups: class id -> group id; anchors are labelled by group and purity is measured on groups.
        region: ``(x0, y0, x1, y1)`` pixel bounds (x1, y1 exclusive) that boxes must lie within.
        min_per_class: anchors each visible group gets first, where it has room.
        bottom_weight: sampling weight of positions whose centre is in the bottom half (others 1).
        max_overlap: largest allowed overlap (intersection over box area) between two boxes.
        max_ignored: largest share of ``ignore_ids`` pixels (sky, void) a box may contain.

    Returns:
        boxes ``(N, 4)`` float32 ``[x, y, w, h]``, labels ``(N,)`` int64 in ``0..G'-1`` where G' is the number
        of groups annotated, assigned through a fresh random permutation per call.

    Raises:
        ValueError: bad shapes or arguments.

    Examples:
        >>> m = np.zeros((90, 160), np.int32); m[:, 80:] = 3
        >>> boxes, labels = simulate_anchors(m, n=6, box_size=16, rng=0)
        >>> boxes.shape, sorted(set(labels.tolist()))
        ((6, 4), [0, 1])
    """
    check_shape(mask, ("H", "W"), "mask")
    if box_size < 1 or n < 0 or not 0 < purity <= 1:
        raise ValueError(f"need box_size >= 1, n >= 0 and 0 < purity <= 1, got {box_size}, {n}, {purity}")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    h, w = mask.shape
    x0, y0, x1, y1 = region if region is not None else (0, 0, w, h)
    x0, y0, x1, y1 = max(0, int(x0)), max(0, int(y0)), min(w, int(x1)), min(h, int(y1))
    empty = (np.zeros((0, 4), np.float32), np.zeros(0, np.int64))
    if n == 0 or x1 - x0 < box_size or y1 - y0 < box_size:
        return empty
    m = mask.astype(np.int64)
    ids = np.unique(m)
    keep = ids[~np.isin(ids, np.asarray(list(ignore_ids), np.int64))]
    lut_keys = keep
    gid = np.array([groups.get(int(k), int(k)) if groups is not None else int(k) for k in lut_keys], np.int64)
    gvals = np.unique(gid)
    if gvals.size == 0:
        return empty
    # group index per pixel (-1 for ignored)
    pos = np.searchsorted(ids, m)
    table = np.full(ids.size, -1, np.int64)
    table[np.searchsorted(ids, lut_keys)] = np.searchsorted(gvals, gid)
    gpix = table[pos]
    onehot = gpix[None] == np.arange(-1, gvals.size)[:, None, None]    # channel 0: ignored pixels
    pur = box_purity(onehot, box_size)                    # (1 + G, H-b+1, W-b+1), top-left indexed
    ok = (pur[1:] >= purity - 1e-6) & (pur[:1] <= max_ignored + 1e-6)
    valid = np.zeros_like(ok)
    valid[:, y0:y1 - box_size + 1, x0:x1 - box_size + 1] = True
    ok &= valid
    ph, pw = ok.shape[1:]
    cy = np.arange(ph)[:, None] + box_size / 2.0
    weight = np.where(cy >= h / 2.0, bottom_weight, 1.0) * np.ones((1, pw))
    free = np.ones((ph, pw), bool)
    counts = ok.reshape(gvals.size, -1).sum(1)
    order = rng.permutation(np.nonzero(counts > 0)[0])
    if order.size == 0:
        return empty
    # schedule: min_per_class rounds over every visible group, then draws weighted by the square root of the area
    sched = list(np.tile(order, min_per_class))
    share = np.sqrt(counts[order]) / np.sqrt(counts[order]).sum()       # big classes get more, not all
    extra = max(0, n - len(sched))
    sched += list(rng.choice(order, size=extra, p=share)) if extra else []
    sched = sched[:n] if len(sched) > n else sched
    r = max(1, int(np.ceil(box_size * (1 - max_overlap))))   # centres closer than r on both axes overlap more
    boxes, glab = [], []
    for g in sched:  # one draw per anchor (about 20), not per pixel
        cand = ok[g] & free
        flat = np.flatnonzero(cand)
        if flat.size == 0:
            continue
        p = weight.ravel()[flat]
        k = flat[rng.choice(flat.size, p=p / p.sum())]
        ty, tx = divmod(int(k), pw)
        boxes.append((tx, ty, box_size, box_size))
        glab.append(g)
        free[max(0, ty - r + 1):ty + r, max(0, tx - r + 1):tx + r] = False
    if not boxes:
        return empty
    glab = np.asarray(glab, np.int64)
    used = np.unique(glab)
    perm = rng.permutation(used.size)
    labels = perm[np.searchsorted(used, glab)]
    return np.asarray(boxes, np.float32), labels.astype(np.int64)
