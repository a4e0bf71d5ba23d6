"""The README's recipe table from the JSON lines that `real_recipe.py row` appends to OUT/rows.jsonl.

    PYTHONPATH=. .venv/bin/python docs/experiments/recipe_table.py /tmp/sw1/rows.jsonl /tmp/sw2/rows.jsonl

One row per distinct set of recipe overrides (validation split only; the profile's recipe is the
baseline the overrides change), with the seeds it was run with: YCOR validation R / ARI (mean and,
for several seeds, the spread max - min), RUGD validation ARI (the YCOR-trained model on another
dataset: a generality check). Rates are left out: several rows overlapped other work on the machine.
"""
from __future__ import annotations

import json
import sys
from collections import defaultdict

import numpy as np

SKIP = {"num_threads"}


def _key(sets: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in sorted(sets.items()) if k not in SKIP) or "(profile recipe)"


def _fmt(vals: list[float]) -> str:
    if not vals:
        return "-"
    return f"{np.mean(vals):.3f}" + (f" ± {(max(vals) - min(vals)) / 2:.3f}" if len(vals) > 1 else "")


def _rng(vals: list[float]) -> str:
    return f"{np.mean(vals):.3f} [{min(vals):.3f}, {max(vals):.3f}]" if vals else "-"


def verdict(row: list[float], base: list[float]) -> str:
    """The rule of docs/experiments/README.md on per-seed mean ARIs: a row replaces the recipe's value only
    if its mean is >= 0.02 higher and every seed's mean lies above every seed's mean of the recipe."""
    if not row or not base or row is base:
        return "-"
    if np.mean(row) >= np.mean(base) + 0.02 and min(row) > max(base):
        return "passes"
    return "worse (ranges separate)" if max(row) < min(base) else "does not pass"


def main(paths: list[str]) -> int:
    rows: dict[str, dict] = defaultdict(lambda: defaultdict(list))
    for p in paths:
        for line in open(p):
            r = json.loads(line)
            if r["split"] != "val" or r["data"] != "ycor":
                continue
            frac = r.get("annotated_fraction")
            d = rows[_key(r["sets"]) if frac is None else f"{_key(r['sets'])}, {frac:.0%} of frames annotated"]
            d["seeds"].append(r["seed"])
            ours = r["scores"]["ours"]
            d["R"].append(ours["ycor"]["accuracy"])
            d["ARI"].append(ours["ycor"]["ari"])
            if "rugd" in ours:
                d["rugd"].append(ours["rugd"]["ari"])
    print("| recipe change (validation) | seeds | YCOR val R | YCOR val ARI | RUGD val ARI | mean val ARI |")
    print("|---|---|---|---|---|---|")
    for k, d in rows.items():
        both = (np.mean(d["ARI"]) + np.mean(d["rugd"])) / 2 if d["rugd"] else float("nan")
        print(f"| {k} | {', '.join(map(str, d['seeds']))} | {_fmt(d['R'])} | {_fmt(d['ARI'])} | {_fmt(d['rugd'])} | "
              f"{both:.3f} |")
    print("\n± is half the range over seeds (max - min) / 2; one seed: no spread.")
    # mean [min, max] over seeds, and the rule against the profile recipe's row (when one of the files has it)
    means = {k: [(a + b) / 2 for a, b in zip(d["ARI"], d["rugd"])] for k, d in rows.items()}
    base = means.get("(profile recipe)", [])
    print("\n| recipe change (validation) | YCOR val ARI | RUGD val ARI | mean | rule |")
    print("|---|---|---|---|---|")
    for k, d in rows.items():
        print(f"| {k} | {_rng(d['ARI'])} | {_rng(d['rugd'])} | {_rng(means[k])} | {verdict(means[k], base)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
