"""Run folders as segmenters: the training width (metadata, recipe, study config) and clip scaling."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from offroadlib.inference.run_model import default_stride, load_run, scaled_config


def test_training_width_sources(tiny_drive, tmp_path):
    _, run = tiny_drive
    assert load_run(run).train_width == 160                      # centres meta (image_width)
    r = tmp_path / "r"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("student*"))
    from offroadlib.method.cluster import load_centres, save_centres

    c, _ = load_centres(r / "clusters" / "centres.npz")
    save_centres(r / "clusters" / "centres.npz", c, {"K": 4})
    assert load_run(r).train_width == 160                        # model.json (train records the frames' width)
    meta = json.loads((r / "model" / "model.json").read_text())
    assert meta.pop("image_width") == 160
    (r / "model" / "model.json").write_text(json.dumps(meta))   # a model from before train recorded it
    assert load_run(r).train_width is None                       # nothing recorded: used as is
    (r / "config.yaml").write_text("parameters:\n  fg_size_1920: 96\n")
    assert load_run(r).train_width == 160                        # study config: 8 px clip = 96 px at 1920
    (r / "recipe.json").write_text(json.dumps({"recipe": {"clip_1920": 48}}))
    rm = load_run(r)
    assert rm.train_width == 320 and rm.config_for(640).fg_size == pytest.approx(16.0)


def test_scaled_config_and_stride(tiny_drive):
    rm = load_run(tiny_drive[1])
    cfg = scaled_config(rm.cfg, 2.0)
    assert cfg.fg_size == 2 * rm.cfg.fg_size and cfg.bg_scale == rm.cfg.bg_scale and scaled_config(rm.cfg, 1.0) is rm.cfg
    assert [default_stride(w) for w in (160, 640, 1024, 1920)] == [1, 3, 5, 9]
    assert np.isfinite(rm.centres).all() and rm.k == 4
