"""The real-frames recipe table: rows of (data, split, recipe overrides, seeds), each trained with
offroadlib.method.recipe.train_recipe (what `train --profile real` runs) and scored through offroadlib.evaluation.evaluate,
beside the random-init encoder and the hand-made features of the same run.

One row:
    PYTHONPATH=. .venv/bin/python docs/experiments/real_recipe.py row --data ycor --split val --seeds 0 1 2 \
        --set pretrain_steps=0
The whole study (validation sweep, choice by validation ARI, then test read once):
    PYTHONPATH=. .venv/bin/python docs/experiments/real_recipe.py study --out runs/real_recipe

Prints one JSON line per trained model and SUMMARY lines (mean, spread = max - min over seeds).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Optional

import yaml

from offroadlib.method.recipe import recipe_from_profile, train_recipe
from offroadlib.study import real_data, real_scores

RUGD_VAL = ["trail-3", "trail-12", "trail-14"]
RUGD_TEST = ["trail-6", "trail-9", "village", "park-2"]
# validation sweep on YCOR (seed 0): each row changes one thing of the profile's recipe
CANDIDATES = {"default": {}, "paper_alexnet_32px": {"arch": "alexnet"},
              "paper_alexnet_64px": {"arch": "alexnet", "input_size": 64},
              "steps_600": {"steps": 600}, "pretrain_800": {"pretrain_steps": 800}, "bf16_off": {"bf16": "off"}}


ANNOTATED_FRACTION = 0.1  # the issue's share of annotated frames (the real profile's data.annotated_fraction)


def manifests(real_dir: str, out: Path, annotated_fraction: float = ANNOTATED_FRACTION) -> dict:
    return {"ycor": real_data.prepare_ycor(real_dir, out / "data", annotated_fraction=annotated_fraction),
            "rugd": real_data.prepare_rugd(real_dir, out / "data", RUGD_VAL, RUGD_TEST)}


def run_row(ms: dict, data: str, split: str, seeds, sets: dict, out: Path, pixels: bool, baselines: bool,
            cross: bool, log, extra: Optional[dict] = None) -> dict:
    train_m = ms[data]
    evals = {data: (train_m, split)}
    if cross:
        other = "rugd" if data == "ycor" else "ycor"
        evals[other] = (ms[other], split)
    rows = []
    for seed in seeds:
        rec = recipe_from_profile("real", {**sets, "seed": seed})
        tag = "_".join(f"{k}-{v}" for k, v in sorted(sets.items())) or "default"
        t0 = time.perf_counter()
        run = train_recipe(train_m, rec, out / "runs" / f"{data}_{tag}_s{seed}")
        t_train = time.perf_counter() - t0
        fns = real_scores.model_fns(run["model"], run["config"], seed, train_m, rec.K, baselines=baselines)
        sc = real_scores.score_split(fns, evals, rec.K, seed, pixels=pixels, train_width=train_m.calibration.width)
        rows.append(sc)
        rec_line = {"data": data, "split": split, "seed": seed, "sets": sets, "train_s": t_train,
                    "score_s": time.perf_counter() - t0 - t_train, "bf16": run["config"].bf16,
                    "pretrain_samples_per_s": run["pretrain"]["samples_per_s"],
                    "train_samples_per_s": run["train"]["samples_per_s"], "scores": sc, **(extra or {})}
        print(json.dumps(rec_line), flush=True)
        log.write(json.dumps(rec_line) + "\n")
        log.flush()
    summ = real_scores.summarise(rows)
    for mo, es in summ.items():
        for e, mets in es.items():
            print(f"SUMMARY {data}->{e} {split} {sets} {mo}: " + ", ".join(
                f"{k} {m:.3f}±{s:.3f}" for k, (m, s, n) in mets.items() if k != "n_frames") + f" (n={len(seeds)})",
                flush=True)
    return summ


def _merge(a: dict, b: dict) -> dict:
    """Two summaries of one row (disjoint seeds) -> one, means weighted by seed counts."""
    out = {}
    for mo in set(a) | set(b):
        out[mo] = {}
        for e in set(a.get(mo, {})) | set(b.get(mo, {})):
            out[mo][e] = {}
            for k in set(a.get(mo, {}).get(e, {})) | set(b.get(mo, {}).get(e, {})):
                parts = [d[mo][e][k] for d in (a, b) if mo in d and e in d[mo] and k in d[mo][e]]
                n = sum(p[2] for p in parts)
                out[mo][e][k] = (sum(p[0] * p[2] for p in parts) / n, max(p[1] for p in parts), n)
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=("row", "study"))
    p.add_argument("--data", choices=("ycor", "rugd"), default="ycor")
    p.add_argument("--split", choices=("val", "test"), default="val")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--out", default="/tmp/real_runs")
    p.add_argument("--real-dir", default="../shared/data")
    p.add_argument("--no-pixels", action="store_true")
    p.add_argument("--no-baselines", action="store_true")
    p.add_argument("--annotated-fraction", type=float, default=ANNOTATED_FRACTION,
                   help="share of all YCOR frames the simulated annotator marks (all in train; the issue fixes 0.1)")
    p.add_argument("--cross", action="store_true", help="also score on the other dataset's split")
    p.add_argument("--base-set", action="append", default=[], help="study: overrides applied to every row (smoke runs)")
    a = p.parse_args()
    parse = lambda items: {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in items)}  # noqa: E731
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ms = manifests(a.real_dir, out, a.annotated_fraction)
    log = open(out / "rows.jsonl", "a")
    if a.mode == "row":
        extra = {"annotated_fraction": a.annotated_fraction} if a.annotated_fraction != ANNOTATED_FRACTION else None
        run_row(ms, a.data, a.split, a.seeds, parse(a.set), out, not a.no_pixels, not a.no_baselines, a.cross, log, extra)
        return 0
    base = parse(a.base_set)
    t0 = time.perf_counter()
    # sized for the shared 2-core budget of this session: validation (YCOR val groups, seed 0) with and
    # without pretraining, then test read once: seeds interleaved (a time-out keeps pairs), baselines of
    # the same seed, pixels with / without superpixels, YCOR-trained models also scored on RUGD's test sequences
    for sets in ({}, {"pretrain_steps": 0}):
        run_row(ms, "ycor", "val", [0], {**sets, **base}, out, False, not sets, False, log)
    for seed in (0, 1, 2):
        for sets in ({}, {"pretrain_steps": 0}):
            run_row(ms, "ycor", "test", [seed], {**sets, **base}, out, True, not sets, True, log)
    print(f"STUDY done in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
