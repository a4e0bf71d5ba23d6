"""Splits by place (offroadlib.data.splits): drive kinds, automatic splits of user manifests."""
import pytest

from offroadlib.data.manifest import Manifest
from offroadlib.data.records import Anchor, Calibration, Frame
from offroadlib.data.splits import auto_split, drive_kind, frames_of, plan_split, split_counts

A = [Anchor(box=(0, 0, 2, 2), label=0), Anchor(box=(4, 4, 2, 2), label=1)]


def _m(frames):
    return Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=frames)


def test_split_by_sequence_keeps_every_sequence_whole():
    fr = [Frame(id=f"{s}{i}", image="x.png", sequence=s, timestamp=float(i), anchors=A if i % 2 else [])
          for s in "abcde" for i in range(4)]
    m, note = auto_split(_m(fr))
    assert "split by sequence" in note
    by_seq = {}
    for f in m.frames:
        by_seq.setdefault(f.sequence, set()).add(f.split)
    assert all(len(v) == 1 for v in by_seq.values())                 # a drive is never cut
    assert sorted(x for v in by_seq.values() for x in v) == ["test", "train", "train", "train", "val"]
    assert all(drive_kind(m, f) == "new_drive" for f in frames_of(m, "test"))
    assert split_counts(m) == {"train": 6, "val": 2, "same_drive": 0, "new_drive": 2}


def test_split_by_time_leaves_a_gap_and_refuses_too_few_frames():
    fr = [Frame(id=str(i), image="x.png", timestamp=float(20 - i), anchors=A) for i in range(20)]  # listed backwards
    plan = plan_split(_m(fr), gap=2)
    t = {s: [fr[i].timestamp for i, x in enumerate(plan.assign) if x == s] for s in ("train", "val", "test")}
    assert max(t["train"]) < min(t["val"]) - 2 and max(t["val"]) < min(t["test"]) - 2   # two frames dropped per cut
    assert plan.assign.count(None) == 4
    m, note = auto_split(_m(fr))
    assert "4 frames between the blocks dropped" in note and len(m.frames) == 16 and all(f.split for f in m.frames)
    for n in (1, 4):
        m, note = auto_split(_m(fr[:n]))
        assert m is None and "too few to split" in note and f"{n} annotated" in note


def test_manifest_with_splits_is_unchanged_and_bad_drive_is_refused():
    fr = [Frame(id="0", image="x.png", split="train", anchors=A), Frame(id="1", image="x.png", split="test", anchors=A)]
    m0 = _m(fr)
    m, note = auto_split(m0)
    assert m is m0 and "as given" in note
    assert [f.id for f in frames_of(m, "test", "same_drive")] == ["1"]
    from offroadlib.errors import OffroadError
    with pytest.raises(OffroadError, match="drive must be"):
        frames_of(m, "test", "other")
