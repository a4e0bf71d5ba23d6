"""``evaluate``: a run folder scored on a manifest's own anchors and masks, the library's numbers."""
from __future__ import annotations

import json

import numpy as np

from offroadlib.cli import main



def test_evaluate_matches_the_library(tiny_drive, tmp_path, capsys):
    man, run = tiny_drive
    assert main(["evaluate", "--model", str(run), "--manifest", str(man), "--json", "--stride", "4"]) == 0
    r = json.loads(capsys.readouterr().out)
    from offroadlib.inference.exact import exact_embed_fn
    from offroadlib.evaluation.evaluate import evaluate_anchors
    from offroadlib.data.manifest import load_manifest
    from offroadlib.inference.run_model import load_run

    m, rm = load_manifest(man), load_run(run)
    a = evaluate_anchors(exact_embed_fn(rm.model, rm.cfg), rm.centres, manifest=m, split="test")
    assert r["anchors"]["n_frames"] == a["n_frames"] >= 1
    np.testing.assert_allclose(r["anchors"]["accuracy"], a["accuracy"])
    assert {row["frame"] for row in r["anchors"]["per_frame"]} <= {f.id for f in m.frames}
    assert 0 <= r["pixels"]["miou"] <= 1 and r["pixels"]["n_frames"] == sum(f.split == "test" for f in m.frames)
    assert main(["evaluate", "--model", str(run), "--manifest", str(man), "--split", "train", "--max-frames", "1"]) == 0
    text = capsys.readouterr().out
    assert "mean" in text and "mIoU" in text
