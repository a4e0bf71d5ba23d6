"""The real profile end to end at a tiny size: `study --profile real` on a YCOR-format folder.

CI has no shared real samples, so the folder is written here in YCOR's own format (JPEG frames,
palette-index masks, classes.csv, split.csv with near-duplicate groups) from synthetic frames whose
classes are mapped to YCOR's. The run must import it by group, train the recipe per seed (notebook 02),
score validation / test groups (03), segment with and without superpixels (04), skip 05 and 06
with their reason (no calibration, no LiDAR), and run 07 and 08 on what the data has.
"""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from PIL import Image

from offroadlib.data.manifest import load_manifest
from offroadlib.data.synth import generate
from offroadlib.study import RunDir, plan, runner

YCOR_CLASSES = [(0, "void", 255, 255, 255), (1, "smooth trail", 178, 176, 153), (2, "traversable grass", 128, 255, 0),
                (3, "rough trail", 156, 76, 30), (4, "puddle", 255, 0, 128), (5, "obstacle", 255, 0, 0),
                (6, "non-traversable low vegetation", 0, 160, 0), (7, "high vegetation", 40, 80, 0),
                (8, "sky", 1, 88, 255)]
# synthetic class id -> YCOR id (paved road, hard earth: smooth trail; soft earth, mud: rough trail; ...)
SYNTH_TO_YCOR = {0: 1, 1: 1, 2: 3, 3: 2, 4: 6, 5: 7, 6: 5, 7: 3, 255: 8}


def write_ycor_folder(root, frames: int = 12, per_group: int = 2):
    """A YCOR-format folder of ``frames`` synthetic frames, ``per_group`` consecutive frames per group."""
    m = load_manifest(generate("A", frames, 3, root / "synth", width=128, height=72, lidar=False, depth=False,
                               annotated_fraction=0.0, test_fraction=0.0, progress=False))
    (root / "ycor_dev" / "images").mkdir(parents=True)
    (root / "ycor_dev" / "masks").mkdir()
    lut = np.zeros(256, np.uint8)
    for s, y in SYNTH_TO_YCOR.items():
        lut[s] = y
    pal = np.zeros((256, 3), np.uint8)
    for c in YCOR_CLASSES:
        pal[c[0]] = c[2:]
    rows = []
    for i, f in enumerate(m.frames):
        stem = f"{i:04d}"
        Image.fromarray(m.load_image(f)).save(root / "ycor_dev" / "images" / f"{stem}.jpg", quality=92)
        mask = Image.fromarray(lut[m.load_mask(f)], mode="P")
        mask.putpalette(pal.ravel().tolist())
        mask.save(root / "ycor_dev" / "masks" / f"{stem}.png")
        rows.append([stem, f"images/{stem}.jpg", f"masks/{stem}.png", i // per_group])
    with open(root / "ycor_dev" / "classes.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([["id", "name", "r", "g", "b"], *YCOR_CLASSES])
    with open(root / "ycor_dev" / "split.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([["file", "image", "mask", "group"], *rows])
    return root


TINY_REAL = ["seeds=[0]", "n_seg_frames=1", "distill_steps=2", "K=3", "k_sweep=[2, 3]", "stride=8",
             "cross_steps=2", "cross_seeds=[0]", "cross_n_neg=2", "cross_batch_size=4", "dim=8",
             "recipe_overrides={steps: 4, batch_size: 4, n_neg: 2, width: 0.125, dim: 8, "
             "pretrain_batch: 8, K: 3, num_threads: 1, bf16: 'off', frame_steps: 2, frame_dim: 4, frame_width: 64}",
             "recipe_ablation={frame_steps: 0}"]


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    if not any(plan.DEFAULT_NOTEBOOKS.glob("0[1-8]_*.ipynb")):
        pytest.skip("no study notebooks in notebooks/")
    base = tmp_path_factory.mktemp("real")
    write_ycor_folder(base / "shared")
    prof = plan.apply_overrides(plan.load_profile("real"), [f"data.real_data_dir={base / 'shared'}",
                                                           f"real_data_dir={base / 'shared'}", *TINY_REAL])
    logs: list[str] = []
    rc = runner.run_study(prof, base / "run", data_dir=base / "data", log=logs.append)
    return rc, base, "\n".join(logs)


def test_real_profile_runs_every_notebook_it_can(real_run):
    rc, base, log = real_run
    assert rc == 0, log
    run = RunDir(base / "run")
    state = run.read_state()
    for n in ("01_annotations", "02_training", "03_clustering", "04_segmentation", "07_cross_scene", "08_real_data"):
        assert state[n]["status"] == "ok", (n, state[n], log)
    for n in ("05_lidar_analysis", "06_mapping"):
        assert state[n]["status"] == "skipped" and "no camera intrinsics" in state[n]["error"], state[n]
    assert "data real: ycor" in log and "no RUGD sample folder" in log
    m = json.loads(run.metrics.read_text())
    assert m["02_training"]["variant"] == "recipe real" and m["02_training"]["loss_of"] == "frame"
    assert m["02_training"]["steps"] == 2  # the frame network alone (frame_weight 1): its 2 steps, no window trained
    pre = json.loads((base / "run" / "recipe" / "seed0" / "pretrain.json").read_text())
    assert pre["config"]["steps"] == 0 and pre["loss_first"] is None  # the real recipe: no pretraining
    ab = m["03_clustering"]["ablation"]  # the same seed without the whole-frame network, scored beside
    assert ab["overrides"] == {"frame_steps": 0} and ab["subsets"]["ycor"]["val"]["ari"]["n"] == 1
    main_cfg = json.loads((base / "run" / "model" / "model.json").read_text())["config"]
    ab_cfg = json.loads((base / "run" / "ablation" / "model" / "model.json").read_text())["config"]
    assert main_cfg["frame"]["dim"] == 4 and main_cfg["frame"]["steps"] == 2 and ab_cfg["frame"] is None
    assert main_cfg["dim"] == ab_cfg["dim"] == 8
    ycor = m["03_clustering"]["subsets"]["ycor"]
    assert ycor["val"]["ari"]["n"] == 1 and ycor["new_drive"]["accuracy"]["n"] == 1  # held-out groups scored
    seg = m["04_segmentation"]
    assert seg["superpixels"] == "slic" and 0.0 <= seg["miou_superpixel"] <= 1.0
    assert seg["path"] == "frame" and seg["distill_steps"] == 0 and not (base / "run" / "student").exists()
    assert set(seg["superpixel_methods"]) == {"ours", "random_init", "handcrafted"}
    assert m["08_real_data"]["available"] == 0  # no RUGD folder: recorded, not a failure


def test_real_profile_needs_its_folder(tmp_path):
    prof = plan.apply_overrides(plan.load_profile("real"), [f"data.real_data_dir={tmp_path / 'none'}"])
    from offroadlib.errors import OffroadError

    with pytest.raises(OffroadError, match="needs the YCOR sample folder"):
        runner.run_study(prof, tmp_path / "run", data_dir=tmp_path / "data", log=lambda s: None)


def test_readme_results_of_a_real_run(real_run):
    from offroadlib.study.readme_results import results_markdown

    rc, base, log = real_run
    md = results_markdown(base / "run")
    assert "| ycor, validation |" in md and "| ycor, test |" in md and "with frame_steps=0: ARI" in md
    assert "mIoU + slic" in md and "| ours |" in md
