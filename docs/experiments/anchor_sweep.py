"""Validation anchor accuracy of one training setting (the sweep behind issue 3's table in the README).

Trains BG256 on subset A of the quick study's data with the quick profile's sizes, overrides given as
JSON, fits K-means (K = 6) on the training anchors and prints, as one JSON line, the mean per-frame
Rand index (and ARI) on the **validation drives** of A, B and C only: a sweep chooses, so it never
reads test frames (issue 13). The README says which earlier choices were made on test frames.

    .venv/bin/python docs/experiments/anchor_sweep.py TAG '{"batch_size": 32, "n_neg": 16, "seed": 2}' [DATA]

DATA defaults to ``data`` (``make data``; the quick profile's subsets carry validation drives). The run
folder goes to ``/tmp/anchor_sweep/TAG``.
"""
import json
import sys
import time

from offroadlib.evaluation import evaluate as ev
from offroadlib.data.manifest import load_manifest
from offroadlib.study.pipeline import train_config
from offroadlib.method.train import train


def main() -> None:
    tag, over = sys.argv[1], json.loads(sys.argv[2])
    data = sys.argv[3] if len(sys.argv) > 3 else "data"
    p = dict(variant="BG256", image_width=320, fg_size_1920=96, input_size=32, n_neg=8, batch_size=16,
             steps=1500, lr=1e-3, tau=0.07, dim=64, seed=0, device="cpu", num_threads=2)
    p.update(over)
    ms = {s: load_manifest(f"{data}/{s}/manifest.yaml") for s in "ABC"}
    cfg = train_config(**p)
    t = time.time()
    res = train(ms["A"], cfg, f"/tmp/anchor_sweep/{tag}", progress=False)
    out = {"tag": tag, **over, "time_s": round(time.time() - t, 1), "split": "val"}
    fn = ev.encoder_embed_fn(res.model, cfg)
    centres, tr = ev.train_centres(fn, ms["A"], 6, 0)
    out["R_train"] = round(ev.anchor_scores(tr, centres)["accuracy"], 3)
    for s in "ABC":
        r = ev.evaluate_anchors(fn, centres, ms[s], "val")
        out["R_val_" + s], out["ARI_val_" + s] = round(r["accuracy"], 3), round(r["ari"], 3)
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
