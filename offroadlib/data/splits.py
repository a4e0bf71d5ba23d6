"""Splits by place: which frames train, which choose (validation), which are scored (test).

A frame's ``split`` is ``train``, ``val`` or ``test``; its ``sequence`` names its drive. A test frame
of a drive that also has training frames is a **same-drive** frame (the paper's kind of held-out
frame: metres away from a training frame, a near-duplicate); a test frame of a drive without any
training frame is a **new-drive** frame (another place). Every choice reads ``val``; ``test`` is
read once, at the end.

User manifests without splits get one from :func:`auto_split`: by sequence when there are at least
three, else by time blocks along the one drive with ``gap`` frames dropped between blocks, so no
scored frame sits next to a training frame.
"""
from __future__ import annotations

from typing import Optional

from .manifest import Manifest
from .records import Frame

__all__ = ["SPLITS", "DRIVES", "train_sequences", "drive_kind", "frames_of", "has_splits", "SplitPlan",
           "plan_split", "auto_split"]

SPLITS = ("train", "val", "test")
DRIVES = ("same_drive", "new_drive")


def train_sequences(m: Manifest) -> set[Optional[str]]:
    """Sequences (drives) of ``m`` that carry training frames."""
    return {f.sequence for f in m.frames if f.split == "train"}


def drive_kind(m: Manifest, f: Frame) -> str:
    """``"same_drive"`` when ``f``'s sequence also has training frames, else ``"new_drive"``."""
    return "same_drive" if f.sequence in train_sequences(m) else "new_drive"


def frames_of(m: Manifest, split: Optional[str] = "test", drive: Optional[str] = None,
              annotated: bool = False) -> list[Frame]:
    """Frames of ``split`` (None: every frame), optionally only ``drive`` (``same_drive`` / ``new_drive``)
    and only those with anchors.

    Examples:
        >>> from offroadlib.data.records import Calibration
        >>> fr = [Frame(id=str(i), image="x.png", sequence=s, split=p) for i, (s, p) in
        ...       enumerate([("a", "train"), ("a", "test"), ("b", "val"), ("c", "test")])]
        >>> m = Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=fr)
        >>> [f.id for f in frames_of(m, "test", "same_drive")], [f.id for f in frames_of(m, "test", "new_drive")]
        (['1'], ['3'])
    """
    if drive is not None and drive not in DRIVES:
        from ..errors import fail

        raise fail(f"drive must be one of {DRIVES}, got '{drive}'")
    seqs = train_sequences(m) if drive else set()
    return [f for f in m.frames if (split is None or f.split == split) and (not annotated or f.anchors)
            and (drive is None or (f.sequence in seqs) == (drive == "same_drive"))]


def has_splits(m: Manifest) -> bool:
    """True when some frame of ``m`` has a split."""
    return any(f.split for f in m.frames)


class SplitPlan:
    """``assign (F,)``: split per frame, or None for a gap frame (dropped); ``note``: one line."""

    def __init__(self, assign: list[Optional[str]], note: str) -> None:
        self.assign, self.note = assign, note


def plan_split(m: Manifest, val_fraction: float = 0.2, test_fraction: float = 0.2, gap: int = 2,
               min_frames: int = 1) -> Optional[SplitPlan]:
    """A split of every frame of ``m`` by place; None when there are too few annotated frames.

    Three or more sequences: whole sequences go to train / val / test (about the given shares, at
    least one sequence each). One or two: the frames, in time order, are cut into three blocks
    (train first, then val, then test) of annotated frames, and the frames between the last
    annotated frame of a block and the first of the next, plus ``gap`` annotated frames at each cut,
    are dropped (fewer annotated frames when they lie so far apart that every cut still drops at
    least ``gap`` frames of the drive). Each split needs at least ``min_frames`` annotated frames.

    Examples:
        >>> from offroadlib.data.records import Anchor, Calibration
        >>> a = [Anchor(box=(0, 0, 2, 2), label=0)]
        >>> fr = [Frame(id=str(i), image="x.png", timestamp=float(i), anchors=a) for i in range(14)]
        >>> m = Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=fr)
        >>> plan_split(m).assign
        ['train', 'train', 'train', 'train', 'train', 'train', None, None, 'val', 'val', None, None, 'test', 'test']
        >>> plan_split(m, min_frames=4) is None
        True
        >>> sparse = [Frame(id=str(i), image="x.png", timestamp=float(i), anchors=a if i % 10 == 0 else [])
        ...           for i in range(40)]  # 4 annotated frames, 10 frames apart
        >>> p = plan_split(Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=sparse))
        >>> [p.assign[i] for i in (0, 10, 20, 30)], p.assign[11:20].count(None)
        (['train', 'train', 'val', 'test'], 9)
    """
    ann = [i for i, f in enumerate(m.frames) if f.anchors]
    seqs = list(dict.fromkeys(m.frames[i].sequence for i in ann))
    if len(seqs) >= 3 and None not in seqs:
        n_val = max(1, int(round(val_fraction * len(seqs))))
        n_test = max(1, int(round(test_fraction * len(seqs))))
        n_tr = len(seqs) - n_val - n_test
        if n_tr < 1:
            return None
        kind = {s: "train" if k < n_tr else "val" if k < n_tr + n_val else "test" for k, s in enumerate(seqs)}
        assign = [kind.get(f.sequence) for f in m.frames]
        note = "split by sequence: " + "; ".join(f"{p} {[s for s in seqs if kind[s] == p]}" for p in SPLITS)
    else:
        order = sorted(range(len(m.frames)), key=lambda i: (m.frames[i].timestamp if m.frames[i].timestamp
                                                             is not None else i, i))
        pos = [k for k, i in enumerate(order) if m.frames[i].anchors]  # positions of annotated frames
        cut = _cut(pos, len(order), val_fraction, test_fraction, gap, min_frames)
        if cut is None:
            return None
        blocks, (n_tr, n_val, n_test), g = cut
        assign = [None] * len(m.frames)
        for name, a, b in blocks:
            for i in order[a:b]:
                assign[i] = name
        note = (f"split by time along {'one sequence' if len(seqs) <= 1 else 'two sequences'}: train {n_tr}, "
                f"val {n_val}, test {n_test} annotated frames; {assign.count(None)} frames between the blocks "
                "dropped" + (f" (at least {gap} at each cut; {g} annotated frames dropped per cut instead of {gap}, "
                             "as the annotated frames lie that far apart)" if g < gap else ""))
    return SplitPlan(assign, note)


def _cut(pos: list[int], n_order: int, val_fraction: float, test_fraction: float, gap: int, min_frames: int):
    """Train / val / test blocks of time-ordered positions: ``(blocks, counts, g)`` or None.

    ``g`` annotated frames are dropped at each cut: ``gap`` when there are enough annotated frames; else
    the largest smaller ``g`` whose cuts still drop at least ``gap`` frames of the drive (annotated
    frames far apart in time are not near-duplicates of each other)."""
    n = len(pos)
    for g in range(int(gap), -1, -1):
        n_val = max(min_frames, int(round(val_fraction * (n - 2 * g))))
        n_test = max(min_frames, int(round(test_fraction * (n - 2 * g))))
        n_tr = n - 2 * g - n_val - n_test
        if n_tr < min_frames:
            continue
        # block k spans order positions [start, end): train from the first frame, test to the last one
        blocks = [("train", 0, pos[n_tr - 1] + 1), ("val", pos[n_tr + g], pos[n_tr + g + n_val - 1] + 1),
                  ("test", pos[n - n_test], n_order)]
        dropped = [blocks[1][1] - blocks[0][2], blocks[2][1] - blocks[1][2]]
        if g == gap or min(dropped) >= gap:
            return blocks, (n_tr, n_val, n_test), g
    return None


def auto_split(m: Manifest, **kw) -> tuple[Optional[Manifest], str]:
    """``(manifest with splits, note)`` for a manifest without splits (unchanged when it has them);
    ``(None, reason)`` when it has too few annotated frames to split (see :func:`plan_split`).
    Gap frames are dropped from the returned manifest (every frame left has a split)."""
    if has_splits(m):
        return m, "splits as given: " + ", ".join(f"{s} {len(frames_of(m, s, annotated=True))}" for s in SPLITS)
    plan = plan_split(m, **kw)
    n = len(m.frames_with_anchors())
    if plan is None:
        return None, (f"{n} annotated frame(s) are too few to split into train, validation and test frames "
                      "apart from each other: nothing is scored (annotate more frames, or give frames a split)")
    frames = [f.model_copy(update={"split": s}) for f, s in zip(m.frames, plan.assign) if s is not None]
    out = m.model_copy(update={"frames": frames})
    out._path = m._path
    return out, plan.note


def split_counts(m: Manifest) -> dict[str, dict[str, int]]:
    """Annotated frames per split and drive kind: ``{"train": n, "val": n, "same_drive": n, "new_drive": n}``."""
    return {"train": len(frames_of(m, "train", annotated=True)), "val": len(frames_of(m, "val", annotated=True)),
            **{d: len(frames_of(m, "test", d, annotated=True)) for d in DRIVES}}

