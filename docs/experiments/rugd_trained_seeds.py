"""Notebook 08's RUGD-trained default on more seeds: the in-dataset case (a new drive's own clicks) over 3 seeds.

    PYTHONPATH=. .venv/bin/python docs/experiments/rugd_trained_seeds.py RUN OUT [--seeds 1 2] [--real ../shared/data]

RUN is a real-profile run folder (its `real/` holds notebook 08's RUGD and RELLIS manifests, its `config.yaml` names
the YCOR one, as `make study PROFILE=real` wrote them); OUT receives one model folder a seed and `rows.jsonl`. For each seed,
exactly what notebook 08 does for its one seed: `train_recipe` on RUGD's 12 frames outside its test sequences with
the real profile's recipe and that seed, K-means (K = 6) on RUGD's training anchors, then anchor R / ARI / NMI and
pixel mIoU on RUGD's held-out test sequences, the RELLIS frame and YCOR's test groups (`real_data.score_real`, the
profile's stride and fast path). Seed 0 is the run's own notebook 08. Test frames: read once, nothing chosen.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import encoder_embed_fn
from offroadlib.method.recipe import recipe_from_profile, train_recipe
from offroadlib.study import real_data
from offroadlib.study.plan import load_profile


def _walk(d):
    """Every ``(key, value)`` of a nested mapping."""
    for k, v in d.items():
        yield k, v
        if isinstance(v, dict):
            yield from _walk(v)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("out")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    a = p.parse_args()
    run, out = Path(a.run), Path(a.out)
    par = load_profile("real")["parameters"]
    rugd = load_manifest(run / "real" / "rugd" / "grouped" / "manifest.yaml")
    evals = {"rugd_test": (rugd, "test")}
    if (run / "real" / "rellis" / "grouped" / "manifest.yaml").exists():
        evals["rellis"] = (load_manifest(run / "real" / "rellis" / "grouped" / "manifest.yaml"), None)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    main = next(v for k, v in _walk(cfg) if k == "manifests")[0]  # the study's main manifest (YCOR)
    evals["ycor_test"] = (load_manifest(main), "test")
    out.mkdir(parents=True, exist_ok=True)
    for seed in a.seeds:
        res = train_recipe(rugd, recipe_from_profile("real", {"seed": seed}), out / f"s{seed}")
        fns = {"rugd_trained": (encoder_embed_fn(res["result"].model, res["config"]), res["config"])}
        sc = real_data.score_real(fns, rugd, evals, int(par["K"]), seed, int(par["real_stride_1920"]),
                                  str(par["segmentation_path"]))
        flat = {k: v for k, v in real_data.flat_scores(sc).items()}
        line = {"seed": seed, "scores": flat, "frame_seconds": (res["frame_net"] or {}).get("seconds")}
        print(json.dumps(line), flush=True)
        with open(out / "rows.jsonl", "a") as f:
            f.write(json.dumps(line) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
