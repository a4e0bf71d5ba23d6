"""A confirmation row on fresh seeds: a recipe change against the recipe, paired by seed (eleventh session).

    PYTHONPATH=. .venv/bin/python docs/experiments/confirm_row.py ROW.jsonl BASE.jsonl [SEED ...]

Both files hold `real_recipe.py row` lines (one per seed). For each seed in both (or the seeds given), the score is
the mean of the two validation ARIs (YCOR val groups, RUGD val sequences), as in every recipe row; the difference is
row minus base. Why a second rule: `dim=16` (dim_rows_11.jsonl, seeds 0-2) gained 0.035 over the recipe, but its
lowest seed (0.612) lay under the recipe's highest (0.614), so the recipe's rule did not pass it. Its seeds 0-2 have
been read, so they cannot confirm it; seeds 3-8 are new for it (the recipe's own seeds 3-8 were trained and read
last session, `ensemble_seed_rows_10.jsonl`, as the ensembles' context).

Rule, declared before the row was trained: the change passes if the mean paired difference over seeds 3-8 is at
least 0.02 and the 95 % bootstrap interval of that mean (10 000 resamples of the seeds, numpy seed 0) lies above 0.
Otherwise the recipe stays.
"""
from __future__ import annotations

import json
import sys

import numpy as np


def scores(path: str) -> dict[int, tuple[float, float]]:
    out = {}
    for line in open(path):
        r = json.loads(line)
        s = r["scores"]["ours"]
        out[int(r["seed"])] = (s["ycor"]["ari"], s["rugd"]["ari"])
    return out


def main(row: str, base: str, *seeds: str) -> int:
    a, b = scores(row), scores(base)
    keep = [int(s) for s in seeds] if seeds else sorted(set(a) & set(b))
    d = np.array([np.mean(a[s]) - np.mean(b[s]) for s in keep])
    for s, v in zip(keep, d):
        print(f"seed {s}: row ycor {a[s][0]:.3f} rugd {a[s][1]:.3f} | base ycor {b[s][0]:.3f} rugd {b[s][1]:.3f} | "
              f"difference {v:+.3f}")
    rng = np.random.default_rng(0)
    boot = d[rng.integers(0, len(d), (10_000, len(d)))].mean(1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    for k, name in ((0, "ycor"), (1, "rugd")):
        print(f"{name}: row {np.mean([a[s][k] for s in keep]):.3f}, base {np.mean([b[s][k] for s in keep]):.3f}")
    ok = d.mean() >= 0.02 and lo > 0
    print(f"mean difference {d.mean():+.3f}, 95 % interval [{lo:+.3f}, {hi:+.3f}] over {len(d)} seeds: "
          f"{'passes' if ok else 'does not pass'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
