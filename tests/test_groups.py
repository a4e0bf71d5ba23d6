"""Class grouping table: name matching, LUT application, errors, grouped manifests."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.adapters.groups import grouped_manifest, load_groups, normalise_name
from offroadlib.data.adapters.rellis3d import load_ontology
from offroadlib.data.adapters.rugd import read_colormap
from offroadlib.errors import OffroadError
from offroadlib.io import write_png
from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
from offroadlib.data.records import ClassInfo, Calibration, Frame

RUGD_NAMES = ["void", "dirt", "sand", "grass", "tree", "pole", "water", "sky", "vehicle", "container/generic-object",
              "asphalt", "gravel", "building", "mulch", "rock-bed", "log", "bicycle", "person", "fence", "bush",
              "sign", "rock", "bridge", "concrete", "picnic-table"]
EXPECT = {  # issue 6 item 2, group names by class name
    "smooth_surface": ["asphalt", "concrete", "bridge"],
    "loose_ground": ["dirt", "sand", "gravel", "mulch", "mud", "rubble"],
    "grass": ["grass"],
    "vegetation": ["tree", "bush"],
    "obstacle": ["rock", "rock-bed", "log", "pole", "fence", "building", "vehicle", "container/generic-object",
                 "object", "bicycle", "person", "sign", "picnic-table", "barrier"],
    "water": ["water", "puddle"],
}


def _classes(names):
    return [ClassInfo(id=i, name=n, color=(i, i, i)) for i, n in enumerate(names)]


def test_normalise_name():
    assert normalise_name(" Rock-Bed ") == "rock_bed"
    assert normalise_name("Picnic Table") == "picnic_table"
    assert normalise_name("container/generic-object") == "container_generic_object"


def test_shipped_table_groups_every_rugd_and_rellis_class_as_the_issue_says():
    t = load_groups()
    assert [g.name for g in t.groups] == list(EXPECT)
    by_name = {g.name: g.id for g in t.groups}
    names = RUGD_NAMES + ["mud", "rubble", "puddle", "barrier", "object"]
    gm = t.map_for(_classes(names))
    for group, members in EXPECT.items():
        for n in members:
            assert gm[names.index(n)] == by_name[group], n
    assert gm.ignored == [names.index("void"), names.index("sky")]
    assert gm[0] == gm[7] == t.ignore_id == 255
    rellis, _ = load_ontology()
    gr = t.map_for(rellis)
    assert gr[34] == by_name["loose_ground"] and gr[31] == by_name["water"] and gr[27] == by_name["obstacle"]


def test_case_insensitive_and_unknown_names_listed():
    t = load_groups()
    gm = t.map_for(_classes(["GRASS", "Rock_Bed"]))
    assert dict(gm) == {0: 2, 1: 4}
    with pytest.raises(OffroadError) as e:
        t.map_for(_classes(["grass", "lava", "snow"]))
    assert "1 'lava'" in str(e.value) and "2 'snow'" in str(e.value) and "class_groups.yaml" in str(e.value)


def test_apply_is_a_lut_and_rejects_unlisted_ids():
    t = load_groups()
    cls = _classes(["void", "dirt", "grass", "tree", "sky"])
    mask = np.array([[0, 1, 2], [3, 4, 1]])
    assert t.apply(mask, cls).tolist() == [[255, 1, 2], [3, 255, 1]]
    gm = t.map_for(cls)
    big = np.random.default_rng(0).integers(0, 5, (200, 300))
    ref = np.vectorize(lambda v: gm[int(v)])(big)
    np.testing.assert_array_equal(gm.apply(big), ref)
    with pytest.raises(OffroadError, match=r"\[7, 9\]"):
        gm.apply(np.array([[0, 7], [9, 1]]))
    with pytest.raises(OffroadError, match=r"\[-1\]"):
        gm.apply(np.array([[-1]]))


def test_user_table_override_and_its_errors(tmp_path: Path):
    p = tmp_path / "t.yaml"
    p.write_text("groups:\n  - {id: 0, name: a, color: [1, 2, 3], classes: [lava]}\n"
                 "  - {id: 1, name: b, color: [1, 2, 3], classes: [snow]}\nignore: [void]\n")
    t = load_groups(p)
    assert dict(t.map_for(_classes(["void", "snow", "Lava"]))) == {0: 255, 1: 1, 2: 0}
    assert [c.name for c in t.group_classes()] == ["a", "b"]
    p.write_text("groups:\n  - {id: 0, name: a, color: [1, 2, 3], classes: [lava]}\n"
                 "  - {id: 1, name: b, color: [1, 2, 3], classes: [LAVA]}\n")
    with pytest.raises(OffroadError, match="listed twice"):
        load_groups(p)
    p.write_text("groups:\n  - {id: 0, name: a, color: [1, 2, 3]}\n")
    with pytest.raises(OffroadError, match=r"t.yaml.*classes"):
        load_groups(p)


def test_grouped_manifest_rewrites_masks_and_keeps_images_in_place(tmp_path: Path):
    rng = np.random.default_rng(1)
    write_png(tmp_path / "d" / "img.png", rng.integers(0, 255, (8, 10, 3), dtype=np.uint8))
    mask = rng.integers(0, 4, (8, 10)).astype(np.uint8)
    write_png(tmp_path / "d" / "mask.png", mask)
    cls = _classes(["void", "asphalt", "bush", "sky"])
    m = Manifest(dataset="t", calibration=Calibration(image_size=(10, 8)), classes=cls, ignore_ids=[0],
                 frames=[Frame(id="f", image="d/img.png", mask="d/mask.png")])
    save_manifest(m, tmp_path / "m.yaml")
    m = load_manifest(tmp_path / "m.yaml")
    g = grouped_manifest(m, None, tmp_path / "g.yaml")
    assert g.frames[0].image == "d/img.png"  # same folder: referenced in place, not copied
    assert [c.name for c in g.classes][:2] == ["smooth_surface", "loose_ground"] and g.ignore_ids == [255]
    lut = np.array([255, 0, 3, 255])
    np.testing.assert_array_equal(g.load_mask(g.frames[0]), lut[mask])
    # elsewhere: the image is placed into the new data folder
    g2 = grouped_manifest(m, None, tmp_path / "other" / "g.yaml")
    assert g2.frames[0].image == "g/images/f.png" and (tmp_path / "other" / "g" / "images" / "f.png").is_file()
    with pytest.raises(OffroadError, match="overwrite"):
        grouped_manifest(m, None, tmp_path / "m.yaml")


def test_synthetic_world_classes_are_all_grouped():
    from offroadlib.data.synth import styles  # a project module: a failing import fails the test, never skips it
    cls = [ClassInfo(id=c, name=n, color=col) for c, n, col in styles.CLASSES]
    gm = load_groups().map_for(cls)
    names = {c.id: c.name for c in cls}
    assert {names[k]: v for k, v in gm.items()}["paved_road"] == 0
    assert gm.ignored == [k for k, n in names.items() if n == "sky"]


def test_import_grouped_command(tmp_path: Path, capsys):
    from offroadlib.cli import main

    write_png(tmp_path / "img.png", np.zeros((4, 5, 3), np.uint8))
    write_png(tmp_path / "mask.png", np.array([[0, 1, 2, 3, 3]] * 4, np.uint8))
    m = Manifest(dataset="t", calibration=Calibration(image_size=(5, 4)),
                 classes=_classes(["void", "mud", "puddle", "lava"]), frames=[Frame(id="f", image="img.png", mask="mask.png")])
    save_manifest(m, tmp_path / "m.yaml")
    assert main(["import", "grouped", "--manifest", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "g.yaml")]) == 1
    assert "3 'lava'" in capsys.readouterr().err and not (tmp_path / "g.yaml").exists()
    t = tmp_path / "t.yaml"
    t.write_text("groups:\n  - {id: 0, name: go, color: [0, 0, 0], classes: [mud, puddle]}\n"
                 "  - {id: 1, name: stop, color: [9, 9, 9], classes: [lava]}\nignore: [void]\n")
    assert main(["import", "grouped", "--manifest", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "g.yaml"),
                 "--groups", str(t)]) == 0
    g = load_manifest(tmp_path / "g.yaml")
    assert g.load_mask(g.frames[0])[0].tolist() == [255, 0, 0, 1, 1] and [c.name for c in g.classes] == ["go", "stop"]


def test_grouping_a_grouped_table_is_the_identity():
    t = load_groups()
    gm = t.map_for(t.group_classes())
    assert dict(gm) == {g.id: g.id for g in t.groups}
