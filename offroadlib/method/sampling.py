"""Contrastive sampling of query / positive / negatives from anchors (paper III-B1).

Per query anchor on frame k, the frame's anchors split into P+ (same label) and P- (different label).
The positive is a clip whose centre lies inside a random anchor of P+; the n negatives are clipped the
same way from random anchors of P- (drawn with replacement, as in the authors' code). Clip centres are
the anchor box centre plus a uniform jitter of up to ``+-jitter`` px per axis, clamped to stay inside
the anchor box (the paper's constraint). The query itself is the unjittered box centre.

Decision on the query's own box: the positive's source is a random anchor of P+ *other than the
query* whenever the label has another anchor on that frame (so the positive is a different patch of
the same surface, the paper's intent); when the query is the only anchor of its label, its own box
is the source (the jitter then supplies the variation). Frames whose anchors carry a single label
have no negatives; they are skipped and counted (``AnchorTable.skipped_frames``).

Random draws are kept apart from their application: :meth:`AnchorTable.draw` returns centres and
frame indices (a :class:`Draw`); :func:`offroadlib.method.patches.compose` turns them into tensors. All
draws are vectorised over the batch with numpy indexing (anchors are sorted by (frame, label) so a
label group and a frame are contiguous ranges); only the set-up loops over frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import OffroadError
from .patches import box_centers

__all__ = ["AnchorTable", "Draw"]


@dataclass
class Draw:
    """One batch of draws. B queries, n negatives each.

    Attributes:
        query_anchor: ``(B,)`` int, row of the query in the table.
        pos_anchor: ``(B,)`` int, row of the positive's source anchor.
        neg_anchor: ``(B, n)`` int, rows of the negatives' source anchors.
        centers: ``(B, 2 + n, 2)`` float32 ``[x, y]``: query, positive, negatives.
        frame: ``(B, 2 + n)`` int, frame index (into the image stack) of every patch.
        group: ``(B, 2 + n)`` int, the (frame, label) group of every patch's source anchor.
    """

    query_anchor: np.ndarray
    pos_anchor: np.ndarray
    neg_anchor: np.ndarray
    centers: np.ndarray
    frame: np.ndarray
    group: np.ndarray


class AnchorTable:
    """All training anchors of a set of frames, ready for vectorised draws.

    Args:
        boxes: per frame, ``(N_k, 4)`` ``[x, y, w, h]`` pixels.
        labels: per frame, ``(N_k,)`` int (meaningful only within the frame).
    Attributes:
        frame, label, box, center: ``(A,)``, ``(A,)``, ``(A, 4)``, ``(A, 2)`` of usable anchors, sorted
            by (frame, label); ``frame`` indexes the input lists. ``group``: ``(A,)``, one id per (frame, label).
        skipped_frames: indices of frames with anchors but a single label (no negatives).
    Raises:
        OffroadError: no frame has two labels.

    Examples:
        >>> t = AnchorTable([np.array([[0, 0, 10, 10], [20, 0, 10, 10], [40, 0, 10, 10]])], [np.array([0, 0, 1])])
        >>> d = t.draw(4, n_neg=2, jitter=2.0, rng=np.random.default_rng(0))
        >>> d.centers.shape, d.frame.shape
        ((4, 4, 2), (4, 4))
    """

    def __init__(self, boxes: Sequence[np.ndarray], labels: Sequence[np.ndarray]) -> None:
        if len(boxes) != len(labels):
            raise OffroadError(f"{len(boxes)} box arrays for {len(labels)} label arrays")
        fr, lab, bx, self.skipped_frames = [], [], [], []
        for k, (b, l) in enumerate(zip(boxes, labels)):  # set-up: one step per frame
            b = np.asarray(b, dtype=np.float32).reshape(-1, 4)
            l = np.asarray(l, dtype=np.int64).reshape(-1)
            if b.shape[0] != l.shape[0]:
                raise OffroadError(f"frame {k}: {b.shape[0]} boxes for {l.shape[0]} labels")
            if b.shape[0] == 0:
                continue
            if np.unique(l).size < 2:
                self.skipped_frames.append(k)
                continue
            fr.append(np.full(l.shape, k))
            lab.append(l)
            bx.append(b)
        if not fr:
            raise OffroadError("no frame has anchors of two or more labels: nothing to contrast")
        frame, label, box = np.concatenate(fr), np.concatenate(lab), np.concatenate(bx)
        order = np.lexsort((label, frame))
        self.frame, self.label, self.box = frame[order], label[order], box[order]
        self.center = box_centers(self.box)
        a = self.frame.size
        # contiguous ranges: group = same (frame, label), frame = same frame
        new_group = np.r_[True, (self.frame[1:] != self.frame[:-1]) | (self.label[1:] != self.label[:-1])]
        new_frame = np.r_[True, self.frame[1:] != self.frame[:-1]]
        gid, fid = np.cumsum(new_group) - 1, np.cumsum(new_frame) - 1
        self.group = gid  # (A,) one id per (frame, label)
        gstart, fstart = np.flatnonzero(new_group), np.flatnonzero(new_frame)
        gcount, fcount = np.diff(np.r_[gstart, a]), np.diff(np.r_[fstart, a])
        self.g_start, self.g_count = gstart[gid], gcount[gid]  # (A,) per anchor
        self.f_start, self.f_count = fstart[fid], fcount[fid]

    def __len__(self) -> int:
        return int(self.frame.size)

    def _clip_centers(self, rows: np.ndarray, jitter: float, rng: np.random.Generator) -> np.ndarray:
        """Jittered centres ``(*rows.shape, 2)`` clamped inside each source anchor's box."""
        c = self.center[rows]
        if jitter > 0:
            c = c + rng.uniform(-jitter, jitter, size=c.shape).astype(np.float32)
        b = self.box[rows]
        lo, hi = b[..., 0:2], b[..., 0:2] + b[..., 2:4] - 1
        return np.clip(c, lo, np.maximum(lo, hi)).astype(np.float32)

    def draw(self, batch: int, n_neg: int, jitter: float, rng: np.random.Generator) -> Draw:
        """Draw ``batch`` queries with one positive and ``n_neg`` negatives each (vectorised).

        Args:
            batch: B (>= 0).
            n_neg: n (>= 1).
            jitter: max centre offset in px (>= 0) for positives and negatives.
            rng: numpy Generator (the only source of randomness).
        Returns:
            :class:`Draw` with centres ``(B, 2 + n, 2)`` and frames ``(B, 2 + n)``.
        """
        if batch < 0 or n_neg < 1 or jitter < 0:
            raise OffroadError(f"need batch >= 0, n_neg >= 1, jitter >= 0; got {batch}, {n_neg}, {jitter}")
        q = rng.integers(0, len(self), size=batch)
        # positive: another anchor of the same (frame, label) group when there is one, else itself
        others = self.g_count[q] - 1
        r = np.floor(rng.random(batch) * np.maximum(others, 1)).astype(np.int64)
        pos = self.g_start[q] + r
        pos = np.where(others > 0, pos + (pos >= q), q)
        # negatives: uniform over the frame's anchors outside the query's label group
        n_out = (self.f_count[q] - self.g_count[q])[:, None]  # (B, 1) >= 1 by construction
        r = np.floor(rng.random((batch, n_neg)) * n_out).astype(np.int64)
        neg = self.f_start[q][:, None] + r
        neg = neg + np.where(neg >= self.g_start[q][:, None], self.g_count[q][:, None], 0)
        centers = np.concatenate([self.center[q][:, None], self._clip_centers(pos[:, None], jitter, rng),
                                  self._clip_centers(neg, jitter, rng)], axis=1)
        rows = np.concatenate([q[:, None], pos[:, None], neg], axis=1)
        return Draw(q, pos, neg, centers.astype(np.float32), self.frame[rows], self.group[rows])
