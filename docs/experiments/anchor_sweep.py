"""Held-out anchor accuracy of one training setting (the sweep behind issue 3's table in the README).

Trains BG256 on subset A of the quick study's data with the quick profile's sizes, overrides given as
JSON, fits KMeans(6) on the training anchors and prints the mean per-frame Rand index on the test
frames of A, B and C as one JSON line.

    .venv/bin/python docs/experiments/anchor_sweep.py TAG '{"batch_size": 32, "n_neg": 16, "seed": 2}' [DATA]

DATA defaults to ``data`` (``make data``). The run folder goes to ``/tmp/anchor_sweep/TAG``.
"""
import json
import sys
import time

import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import rand_score

from offroadlib.embed import embed_anchors
from offroadlib.manifest import load_manifest
from offroadlib.study.pipeline import train_config
from offroadlib.train import train


def mean_rand(s, pred) -> float:
    return float(np.mean([rand_score(s.labels[s.frame_index == k], pred[s.frame_index == k])
                          for k in np.unique(s.frame_index)]))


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
    out = {"tag": tag, **over, "time_s": round(time.time() - t, 1)}
    tr = embed_anchors(res.model, ms["A"], cfg, "train")
    km = KMeans(6, n_init=10, random_state=0).fit(tr.features)
    out["R_train"] = round(mean_rand(tr, km.labels_), 3)
    for s in "ABC":
        te = embed_anchors(res.model, ms[s], cfg, "test")
        out["R_" + s] = round(mean_rand(te, km.predict(te.features)), 3)
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
