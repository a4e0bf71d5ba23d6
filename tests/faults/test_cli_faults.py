"""The CLIs (validate, train, synth, study) on bad input: exit != 0, one ``error:`` line naming the
file and the field, no traceback, no output created or changed. Most cases run ``offroadlib.cli.main``
in process; a few run a real ``python -m offroadlib`` subprocess for the no-traceback property."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from .faultkit import make_dataset, read_doc, write_doc

TINY = ["--set", "dim=8", "--set", "width=0.0625", "--set", "input_size=32", "--set", "fg_size=4", "--set", "bg_scale=2",
        "--set", "batch_size=4", "--set", "n_neg=2", "--set", "steps=2",
        "--set", "device=cpu", "--set", "num_threads=1", "--no-progress"]


# --- validate --------------------------------------------------------------------------------------------
VALIDATE_CASES = [
    ("box off image", lambda d: d["frames"][0]["anchors"].__setitem__(0, {"box": [14, 10, 4, 4], "label": 0}),
     ["manifest.yaml", "frame '000000'", "anchors[0].box"]),
    ("NaN pose", lambda d: d["frames"][1]["pose"].__setitem__("position", [float("nan"), 0, 0]),
     ["manifest.yaml", "frame '000001'", "pose"]),
    ("missing image", lambda d: d["frames"][1].__setitem__("image", "images/gone.png"),
     ["manifest.yaml", "frame '000001'", "image"]),
    ("path escape", lambda d: d["frames"][1].__setitem__("mask", "../../etc/passwd"),
     ["manifest.yaml", "frame '000001'", "mask", "escapes"]),
    ("extra field", lambda d: d.__setitem__("frame", []), ["manifest.yaml", "frame"]),
    ("duplicate id", lambda d: d["frames"][1].__setitem__("id", "000000"), ["manifest.yaml", "frames[1]", "id"]),
]


@pytest.mark.parametrize("case,mutate,names", VALIDATE_CASES, ids=[c[0] for c in VALIDATE_CASES])
def test_validate_refuses(dataset, fault, case, mutate, names):
    doc = read_doc(dataset)
    mutate(doc)
    write_doc(dataset, doc)
    fault.cli_refuses(["validate", dataset], names, watch=[dataset.parent.parent], name=f"validate: {case}")


def test_validate_images_refuses_bad_pixels(dataset, fault):
    p = dataset.parent / "images" / "000001.png"
    p.write_bytes(p.read_bytes()[:50])
    fault.cli_refuses(["validate", "--images", dataset], ["frame '000001'", "image", "000001.png"],
                      watch=[dataset.parent], name="validate --images: truncated image")
    p.write_bytes((dataset.parent / "images" / "000000.png").read_bytes())
    m = dataset.parent / "masks" / "000001.png"
    from offroadlib.io import write_png

    write_png(m, np.zeros((5, 5), np.uint8))
    fault.cli_refuses(["validate", "--images", dataset], ["frame '000001'", "mask"],
                      watch=[dataset.parent], name="validate --images: mask of the wrong size")


def test_validate_missing_and_malformed(tmp_path, fault):
    fault.cli_refuses(["validate", tmp_path / "none.yaml"], ["none.yaml", "not found"], watch=[tmp_path], name="validate: missing")
    (tmp_path / "m.yaml").write_text("frames: [\n")
    fault.cli_refuses(["validate", tmp_path / "m.yaml"], ["m.yaml", "malformed YAML"], watch=[tmp_path], name="validate: malformed")
    fault.cli_refuses(["validate"], ["manifest"], watch=[tmp_path], name="validate: no argument")
    fault.cli_refuses(["nosuchcommand"], ["nosuchcommand"], watch=[tmp_path], name="unknown command")


# --- train -------------------------------------------------------------------------------------------------
SET_CASES = [
    ("steps a word", "steps=many", ["steps"]),
    ("unknown key", "temperature=0.1", ["temperature"]),
    ("no equals", "steps", ["--set", "steps"]),
    ("tau zero", "tau=0", ["tau"]),
    ("negative lr", "lr=-1", ["lr"]),
    ("zero batch", "batch_size=0", ["batch_size"]),
    ("bg_scale below 1", "bg_scale=0.5", ["bg_scale"]),
    ("flip probability 2", "augment.hflip=2", ["hflip"]),
    ("augment a string", "augment=yes please", ["augment"]),
    ("dim a list", "dim=[1, 2]", ["dim"]),
    ("lr NaN", "lr=.nan", ["lr"]),
    ("unknown device", "device=tpu", ["device"]),
]


@pytest.mark.parametrize("case,item,names", SET_CASES, ids=[c.values[0] if hasattr(c, "marks") else c[0] for c in SET_CASES])
def test_train_bad_set_refused(dataset, tmp_path, fault, case, item, names):
    fault.cli_refuses(["train", "--manifest", dataset, "--out", tmp_path / "out", *TINY, "--set", item], names,
                      watch=[tmp_path], name=f"train --set {case}")


def _anchors(dataset, fn):
    doc = read_doc(dataset)
    for f in doc["frames"]:
        fn(f)
    write_doc(dataset, doc)


@pytest.mark.parametrize("case", ["no anchors", "one label per frame", "split absent",
                                  "missing manifest", "variant unknown"])
def test_train_unusable_data_refused(dataset, tmp_path, fault, case):
    argv = ["train", "--manifest", dataset, "--out", tmp_path / "out", *TINY]
    names = ["manifest.yaml"]
    if case == "no anchors":
        _anchors(dataset, lambda f: f.pop("anchors"))
        names += ["split 'train'"]
    elif case == "one label per frame":
        _anchors(dataset, lambda f: [a.__setitem__("label", 0) for a in f["anchors"]])
        names += ["two or more labels"]
    elif case == "split absent":
        argv += ["--split", "val"]
        names += ["split 'val'"]
    elif case == "missing manifest":
        argv[2] = str(tmp_path / "nope.yaml")
        names = ["nope.yaml", "not found"]
    else:
        argv += ["--variant", "huge"]
        names = ["huge"]
    fault.cli_refuses(argv, names, watch=[tmp_path], name=f"train: {case}")


def test_train_out_is_a_file_refused(dataset, tmp_path, fault):
    out = tmp_path / "out.txt"
    out.write_text("keep me")
    fault.cli_refuses(["train", "--manifest", dataset, "--out", out, *TINY], ["out.txt"], watch=[tmp_path],
                      name="train --out is a file")


def test_train_resume_faults(dataset, tmp_path, fault):
    out = tmp_path / "out"
    base = ["train", "--manifest", dataset, "--out", out, *TINY]
    fault.cli_refuses([*base, "--resume"], ["checkpoint.pt", "not found"], watch=[tmp_path], name="resume without checkpoint")
    from offroadlib.cli import main

    assert main([str(a) for a in base]) == 0  # a real (2-step) run to resume from
    fault.cli_refuses([*base, "--resume", "--set", "lr=0.5"], ["checkpoint.pt", "lr"], watch=[tmp_path],
                      name="resume with another config")
    doc = read_doc(dataset)
    doc["frames"][0]["anchors"][0]["box"] = [1, 1, 4, 4]
    write_doc(dataset, doc)
    fault.cli_refuses([*base, "--resume"], ["checkpoint.pt", "hashes"], watch=[tmp_path], name="resume with other data")


# --- synth -------------------------------------------------------------------------------------------------
SYNTH_ARGS = ["--frames", "1", "--width", "32", "--height", "16", "--no-lidar", "--quiet"]
SYNTH_CASES = [
    ("zero frames", ["--subset", "A", "--frames", "0"], ["frames"]),
    ("image too small", ["--subset", "A", "--width", "8"], ["8x16"]),
    ("fraction above 1", ["--subset", "A", "--annotated-fraction", "1.5"], ["annotated_fraction"]),
    ("fractions sum above 1", ["--subset", "A", "--annotated-fraction", "0.6", "--test-fraction", "0.6"], ["test_fraction"]),
    ("unknown subset", ["--subset", "D"], ["--subset"]),
    ("no subset", [], ["--subset"]),
    ("frames a word", ["--subset", "A", "--frames", "ten"], ["--frames"]),
    ("missing recipe", ["--recipe", "RECIPE_MISSING"], ["nope.yaml", "not found"]),
    ("malformed recipe", ["--recipe", "RECIPE_MALFORMED"], ["recipe.yaml", "malformed YAML"]),
    ("recipe a list", ["--recipe", "RECIPE_LIST"], ["recipe.yaml", "subset"]),
    ("recipe unknown key", ["--recipe", "RECIPE_EXTRA"], ["recipe.yaml", "colour"]),
    ("recipe frames a word", ["--recipe", "RECIPE_TYPE"], ["recipe.yaml", "frames"]),
    ("recipe unknown subset", ["--recipe", "RECIPE_SUBSET"], ["recipe.yaml", "subset"]),
    ("negative anchors", ["--subset", "A", "--annotated-fraction", "1", "--test-fraction", "0", "--anchors", "-1"], ["anchors"]),
    ("zero beams", ["--subset", "A", "--beams", "0"], ["beams"]),
]


def _synth_case_ids():
    return [c.values[0] if hasattr(c, "marks") else c[0] for c in SYNTH_CASES]


@pytest.mark.parametrize("case,extra,names", SYNTH_CASES, ids=_synth_case_ids())
def test_synth_refuses(tmp_path, fault, case, extra, names):
    rec = tmp_path / "recipe.yaml"
    recipes = {"RECIPE_MISSING": None, "RECIPE_MALFORMED": "subset: [A\n", "RECIPE_LIST": "- A\n",
               "RECIPE_EXTRA": "subset: A\ncolour: red\n", "RECIPE_TYPE": "subset: A\nframes: ten\n",
               "RECIPE_SUBSET": "subset: Z\nframes: 1\n"}
    extra = list(extra)
    for i, a in enumerate(extra):
        if a in recipes:
            if recipes[a] is None:
                extra[i] = str(tmp_path / "nope.yaml")
            else:
                rec.write_text(recipes[a])
                extra[i] = str(rec)
    out = tmp_path / "synth"
    out.mkdir()
    (out / "keep.txt").write_text("an earlier file")
    args = SYNTH_ARGS + extra if "--recipe" not in extra else extra + ["--quiet", "--no-lidar"]
    if "--beams" in extra:
        args.remove("--no-lidar")
    fault.cli_refuses(["synth", "--out", out, *args], names, watch=[tmp_path], name=f"synth: {case}")


# --- study -------------------------------------------------------------------------------------------------
def test_study_refuses(tmp_path, fault):
    w = [tmp_path]
    fault.cli_refuses(["study", "--profile", "huge", "--out", tmp_path / "run"], ["huge", "profile"], watch=w,
                      name="study: unknown profile")
    p = tmp_path / "p.yaml"
    p.write_text("parameters: [\n")
    fault.cli_refuses(["study", "--profile", p, "--out", tmp_path / "run"], ["p.yaml", "malformed YAML"], watch=w,
                      name="study: malformed profile")
    p.write_text("parameters: 3\n")
    fault.cli_refuses(["study", "--profile", p, "--out", tmp_path / "run"], ["p.yaml", "parameters"], watch=w,
                      name="study: parameters not a mapping")
    p.write_text("!!python/object/apply:os.system ['touch PWNED']\n")
    fault.cli_refuses(["study", "--profile", p, "--out", tmp_path / "run"], ["p.yaml", "malformed YAML"], watch=w,
                      name="study: python tag in profile")
    assert not Path("PWNED").exists()
    fault.cli_refuses(["study", "--profile", "tiny", "--set", "stepz=3", "--out", tmp_path / "run"], ["stepz"], watch=w,
                      name="study: unknown --set key")
    fault.cli_refuses(["study", "--profile", "tiny", "--set", "steps", "--out", tmp_path / "run"], ["steps", "key=value"],
                      watch=w, name="study: --set without value")
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    p.write_text("parameters: {seed: 0}\ndata: {}\n")
    fault.cli_refuses(["study", "--profile", p, "--notebooks", nbs, "--out", tmp_path / "run", "--no-report"],
                      ["nbs", "notebooks"], watch=[tmp_path / "nbs", p], name="study: no notebooks")


# --- real subprocesses: no traceback ------------------------------------------------------------------------
def test_subprocess_cli_prints_no_traceback(dataset, tmp_path, fault):
    doc = read_doc(dataset)
    doc["frames"][0]["pose"]["quaternion"] = [2.0, 0.0, 0.0, 0.0]
    write_doc(dataset, doc)
    w = [tmp_path]
    fault.subprocess_refuses(["validate", dataset], ["manifest.yaml", "frame '000000'", "pose", "unit"], watch=w,
                             name="subprocess validate: non-unit quaternion")
    fault.subprocess_refuses(["train", "--manifest", dataset, "--out", tmp_path / "o", *TINY], ["manifest.yaml", "pose"],
                             watch=w, name="subprocess train: bad manifest")
    fault.subprocess_refuses(["synth", "--subset", "Q", "--out", tmp_path / "s"], ["Q"], watch=w,
                             name="subprocess synth: unknown subset")
