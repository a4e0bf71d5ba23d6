"""The simulated annotator over a manifest: anchors drawn on the frames' masks (``anchors simulate``).

Labels are class ids or, with a :class:`~offroadlib.data.adapters.groups.GroupTable`, traversability groups.
Box side: 32 px per 640 px of image width unless ``box_size``. Each frame's draw is seeded by
``(seed, crc32(frame id))``: the same seed gives the same anchors whatever the frame order or selection.
"""
from __future__ import annotations

import zlib
from collections import Counter

import numpy as np

from ...errors import fail
from ..records import Anchor
from ._anchors import default_box_size

__all__ = ["simulate_manifest_anchors", "frame_seed"]


def frame_seed(seed: int, frame_id: str) -> int:
    """Per-frame seed from the run seed and the frame id (order-independent).

    >>> frame_seed(0, "a") == frame_seed(0, "a") != frame_seed(1, "a")
    True
    """
    return int(np.random.SeedSequence([seed, zlib.crc32(frame_id.encode())]).generate_state(1)[0])


def simulate_manifest_anchors(m, per_frame: int = 20, seed: int = 0, groups=None, frames: str = "all",
                              box_size=None, purity: float = 0.9):
    """Return a copy of manifest ``m`` whose selected frames carry simulated anchors.

    Args:
        m: a loaded manifest with masks.
        groups: a :class:`~offroadlib.data.adapters.groups.GroupTable` (labels = groups) or None (classes).
        frames: ``train``, ``test`` or ``all`` (frames without a mask are skipped).
    Returns:
        ``(manifest, stats)``, stats = {frames, anchors, empty, single_label}.
    Raises:
        OffroadError: no frame selected, annotator missing.
    """
    try:
        from ..annotate import simulate_anchors
    except ImportError as exc:
        raise fail(f"the simulated annotator offroadlib.data.annotate.simulate_anchors is not available ({exc})") from None
    if per_frame < 1:
        raise fail(f"needs at least 1 anchor per frame, got {per_frame}", None, None, "--per-frame")
    sel = [f for f in m.frames if f.mask and (frames == "all" or f.split == frames)]
    if not sel:
        splits = Counter(f.split for f in m.frames if f.mask)
        raise fail(f"no frame with a mask in split '{frames}' (frames with masks per split: {dict(splits)})",
                   m.path, None, "--frames")
    gm = groups.map_for(m.classes or []) if groups is not None else None
    ignore = [groups.ignore_id] if groups is not None else list(m.ignore_ids)
    side = default_box_size(m.calibration.width) if box_size is None else int(box_size)
    if not 1 <= side <= min(m.calibration.image_size):
        raise fail(f"box side must lie in [1, {min(m.calibration.image_size)}] px, got {side}", None, None, "--box-size")
    new = m.model_copy(deep=True)
    by_id = {f.id: f for f in new.frames}
    stats = Counter()
    for f in sel:
        mask = m.load_mask(f)
        if gm is not None:
            mask = gm.apply(mask, f"{m.path}: frame '{f.id}'")
        try:
            boxes, labels = simulate_anchors(mask, n=per_frame, box_size=side, purity=purity,
                                             rng=frame_seed(seed, f.id), ignore_ids=tuple(ignore))
        except ValueError as exc:
            raise fail(str(exc), m.path, f"frame '{f.id}'", "simulate") from None
        boxes, labels = np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(labels).reshape(-1)
        by_id[f.id].anchors = [Anchor(box=tuple(b), label=int(lab)) for b, lab in zip(boxes.tolist(), labels.tolist())]
        stats["frames"] += 1
        stats["anchors"] += len(labels)
        stats["empty"] += len(labels) == 0
        stats["single_label"] += len(set(labels.tolist())) == 1
    return new, dict(stats)
