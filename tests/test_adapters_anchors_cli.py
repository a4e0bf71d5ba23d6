"""``anchors simulate``: seeded, pure boxes on masks, by class or by group, frame selection."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import offroadlib.data.annotate  # noqa: E402,F401  a project module: a failing import fails, never skips

from offroadlib.data.adapters.simulate import frame_seed  # noqa: E402
from offroadlib.data.adapters.groups import load_groups  # noqa: E402
from offroadlib.cli import main  # noqa: E402
from offroadlib.io import write_png  # noqa: E402
from offroadlib.data.manifest import Manifest, load_manifest, save_manifest  # noqa: E402
from offroadlib.data.records import Calibration, ClassInfo, Frame

W, H = 128, 96
NAMES = ["void", "asphalt", "concrete", "grass", "tree", "sky"]


def _manifest(tmp: Path) -> Path:
    rng = np.random.default_rng(0)
    frames = []
    for i, split in enumerate(["train", "train", "test"]):
        m = np.zeros((H, W), np.uint8)
        m[: H // 3] = 5                    # sky
        m[H // 3:, : W // 4] = 1           # asphalt   \ both smooth_surface
        m[H // 3:, W // 4: W // 2] = 2     # concrete  /
        m[H // 3:, W // 2: 3 * W // 4] = 3  # grass
        m[H // 3:, 3 * W // 4:] = 4        # tree
        write_png(tmp / "img" / f"{i}.png", rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        write_png(tmp / "mask" / f"{i}.png", m)
        frames.append(Frame(id=f"f{i}", image=f"img/{i}.png", mask=f"mask/{i}.png", split=split, sequence=f"s{i}"))
    man = Manifest(dataset="t", calibration=Calibration(image_size=(W, H)), ignore_ids=[0, 5],
                   classes=[ClassInfo(id=i, name=n, color=(i, i, i)) for i, n in enumerate(NAMES)], frames=frames)
    return save_manifest(man, tmp / "m.yaml")


def _purity(mask, boxes, labels, lut=None):
    """Per box: (majority id, its share), and whether labels <-> majority ids are one-to-one."""
    maj = []
    for x, y, w, h in boxes.astype(int):
        patch = mask[y:y + h, x:x + w]
        if lut is not None:
            patch = lut[patch]
        vals, counts = np.unique(patch, return_counts=True)
        maj.append((int(vals[counts.argmax()]), counts.max() / patch.size))
    ids = [a for a, _ in maj]
    one_to_one = len(set(zip(labels.tolist(), ids))) == len(set(labels.tolist())) == len(set(ids))
    return maj, one_to_one


def test_simulate_by_class_is_seeded_pure_and_skips_ignored(tmp_path: Path):
    m = _manifest(tmp_path)
    out = tmp_path / "a.yaml"
    assert main(["anchors", "simulate", "--manifest", str(m), "--per-frame", "12", "--seed", "3", "--out", str(out),
                 "--box-size", "16"]) == 0
    a = load_manifest(out)
    mask = a.load_mask(a.frames[0])
    for f in a.frames:
        boxes, labels = f.anchor_boxes(), f.anchor_labels()
        assert 8 <= len(boxes) <= 12 and (boxes[:, 2:] == 16).all()
        maj, one_to_one = _purity(mask, boxes, labels)
        assert all(share >= 0.9 for _, share in maj) and one_to_one
        assert not {i for i, _ in maj} & {0, 5}  # void and sky never annotated
        assert len(set(labels.tolist())) == 4
    again = tmp_path / "b.yaml"
    main(["anchors", "simulate", "--manifest", str(m), "--per-frame", "12", "--seed", "3", "--out", str(again),
          "--box-size", "16"])
    other = tmp_path / "c.yaml"
    main(["anchors", "simulate", "--manifest", str(m), "--per-frame", "12", "--seed", "4", "--out", str(other),
          "--box-size", "16"])
    b, c = load_manifest(again), load_manifest(other)
    np.testing.assert_array_equal(a.frames[1].anchor_boxes(), b.frames[1].anchor_boxes())
    assert not np.array_equal(a.frames[1].anchor_boxes(), c.frames[1].anchor_boxes())
    assert frame_seed(3, "f1") != frame_seed(3, "f2")


def test_simulate_by_group_and_frame_selection_in_place(tmp_path: Path, capsys):
    m = _manifest(tmp_path)
    assert main(["anchors", "simulate", "--manifest", str(m), "--groups", "--frames", "train", "--seed", "0"]) == 0
    a = load_manifest(m)  # updated in place
    assert [len(f.anchors) > 0 for f in a.frames] == [True, True, False]
    gm = load_groups().map_for(a.classes)
    mask = a.load_mask(a.frames[0])
    maj, one_to_one = _purity(mask, a.frames[0].anchor_boxes(), a.frames[0].anchor_labels(), gm.lut)
    assert one_to_one and {i for i, _ in maj} == {0, 2, 3}  # smooth surface, grass, vegetation
    assert (a.frames[0].anchor_boxes()[:, 2] == 6).all()  # 32 px per 640 px of width: 128 -> 6
    assert main(["anchors", "simulate", "--manifest", str(m), "--out", str(tmp_path / "sub" / "x.yaml")]) == 1
    assert "must lie in the manifest's folder" in capsys.readouterr().err
