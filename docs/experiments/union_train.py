"""Does adding the other public dataset's annotated frames to a new drive's own help? (tenth session; validation only.)

    PYTHONPATH=. .venv/bin/python docs/experiments/union_train.py OUT

OUT as for transfer_init.py, after it ran (it reuses OUT/runs/ycor_default_s<seed> and
OUT/transfer/rugd_scratch_s<seed>: the ``scratch`` rows). ``union``: one recipe training per seed on the YCOR and
the RUGD training splits together (`train_recipe` with both manifests: 12 + 8 annotated frames, and YCOR's 60
unlabelled ones, which the recipe does not use without pretraining); each dataset's validation split is scored with
K-means on that dataset's own training anchors, as in ``scratch``. No validation or test frame is trained on.
The union model is trained at YCOR's width; RUGD's windows are scaled to RUGD's width when it is scored, as in every
recipe row (the first run of this script left that out and scored RUGD with YCOR-sized clips: union RUGD val 0.569
[0.524, 0.658], mean 0.524 [0.499, 0.565]; corrected in the commit after it, before the rerun was read).

Declared before any row was read: the same rule as transfer_init.py (per-seed mean of the two validation ARIs at
least 0.02 above ``scratch``'s, each seed above each of ``scratch``'s). Seeds 0, 1, 2.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from offroadlib.method.checkpoint import load_model
from offroadlib.method.recipe import recipe_from_profile, train_recipe

sys.path.insert(0, str(Path(__file__).parent))
from transfer_init import datasets, finish, record, val_ari  # noqa: E402


def main(out: str) -> int:
    o = Path(out)
    yc, ru = datasets(o)
    rows: dict[str, list[float]] = {}
    means: dict[str, list[float]] = {"scratch": [], "union": []}
    for seed in (0, 1, 2):
        t0 = time.perf_counter()
        y_model, y_cfg = load_model(o / f"runs/ycor_default_s{seed}/model")
        r_model, r_cfg = load_model(o / f"transfer/rugd_scratch_s{seed}/model")
        run = train_recipe([yc, ru], recipe_from_profile("real", {"seed": seed}), o / f"union/s{seed}")
        u_model, u_cfg = run["model"], run["config"]
        sc = {("scratch", "ycor"): val_ari(y_model, y_cfg, yc, seed),
              ("scratch", "rugd"): val_ari(r_model, r_cfg, ru, seed),
              ("union", "ycor"): val_ari(u_model, u_cfg, yc, seed),
              ("union", "rugd"): val_ari(u_model, u_cfg, ru, seed, yc.calibration.width)}
        # context, not a row: the YCOR-only model on RUGD val with K-means on RUGD's training anchors
        ctx = val_ari(y_model, y_cfg, ru, seed, yc.calibration.width)
        rows.setdefault("context: ycor model, rugd val, rugd centres", []).append(ctx)
        record(sc, rows, means, seed, t0)
    finish(rows, means)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
