"""Does a model trained on another public off-road dataset give a better start on a new drive? (tenth session;
validation only.)

    PYTHONPATH=. .venv/bin/python docs/experiments/transfer_init.py OUT

OUT is a `real_recipe.py row ... --out OUT` folder: OUT/data holds the YCOR and RUGD manifests, and
OUT/runs/ycor_default_s<seed>/model the recipe's YCOR models of seeds 0-2 (reused, not retrained). Each of the
two datasets plays the user's new drive once, the other the public data trained on first:

- ``scratch`` (the recipe as it is): YCOR val scored by the YCOR-trained model, RUGD val by a model trained with
  the recipe on RUGD's 8 training frames (5 sequences), K-means on that dataset's own training anchors;
- ``transfer``: the same trainings, but started from the other dataset's recipe model of the same seed (YCOR
  fine-tuned from the RUGD model, RUGD from the YCOR model) instead of the seeded random start. Same steps,
  learning rate, schedule; the other dataset's validation and test frames are never trained on.

Declared before any row was read: the recipe's rule on the per-seed means of the two validation ARIs (at least
0.02 above ``scratch``'s mean, and each of the three seeds' means above each of ``scratch``'s). Seeds 0, 1, 2.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from offroadlib.data.manifest import load_manifest
from offroadlib.device import resolve_device
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn
from offroadlib.method.recipe import recipe_from_profile, train_recipe
from offroadlib.method.train import train

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import print_rows  # noqa: E402
from recipe_table import verdict  # noqa: E402


def fine_tune(m, seed: int, init: torch.nn.Module, out: Path):
    """The recipe's anchor training on ``m``, started from ``init``'s weights (pretrain_steps is 0 in the recipe)."""
    rec = recipe_from_profile("real", {"seed": seed})
    cfg = rec.train_config(m.calibration.width, resolve_device(rec.device))
    if rec.num_threads:
        torch.set_num_threads(int(rec.num_threads))
    torch.manual_seed(cfg.seed)
    state = {k: v.detach().clone() for k, v in init.state_dict().items()}
    return train([m], cfg, out, split="train", init_state=state).model, cfg


def val_ari(model, cfg, m, seed: int, train_width: Optional[int] = None) -> float:
    """Mean per-frame ARI on ``m``'s validation anchors, K-means (K = 6) on its training anchors; a model trained at
    another image width (``train_width``) has its clip scaled to ``m``'s, as every recipe row is scored."""
    fn = embed_at_width(encoder_embed_fn(model, cfg), m.calibration.width, train_width)
    c = fit_centres(embed_anchors(fn, m, "train").features, 6, seed)
    return anchor_scores(embed_anchors(fn, m, "val"), c)["ari"]


def datasets(o: Path):
    """The YCOR and RUGD manifests of a `real_recipe.py` output folder."""
    return load_manifest(o / "data/grouped/ycor/manifest.yaml"), load_manifest(o / "data/grouped/rugd/manifest.yaml")


def main(out: str) -> int:
    o = Path(out)
    yc, ru = datasets(o)
    rows: dict[str, list[float]] = {}
    means: dict[str, list[float]] = {"scratch": [], "transfer": []}
    for seed in (0, 1, 2):
        t0 = time.perf_counter()
        y_model, y_cfg = load_model(o / f"runs/ycor_default_s{seed}/model")
        r_run = train_recipe(ru, recipe_from_profile("real", {"seed": seed}), o / f"transfer/rugd_scratch_s{seed}")
        r_model, r_cfg = r_run["model"], r_run["config"]
        yt_model, yt_cfg = fine_tune(yc, seed, r_model, o / f"transfer/ycor_from_rugd_s{seed}/model")
        rt_model, rt_cfg = fine_tune(ru, seed, y_model, o / f"transfer/rugd_from_ycor_s{seed}/model")
        sc = {("scratch", "ycor"): val_ari(y_model, y_cfg, yc, seed),
              ("scratch", "rugd"): val_ari(r_model, r_cfg, ru, seed),
              ("transfer", "ycor"): val_ari(yt_model, yt_cfg, yc, seed),
              ("transfer", "rugd"): val_ari(rt_model, rt_cfg, ru, seed)}
        record(sc, rows, means, seed, t0)
    finish(rows, means)
    return 0


def record(sc: dict, rows: dict, means: dict, seed: int, t0: float) -> None:
    """Add one seed's ``{(row, dataset): ARI}`` to the per-dataset rows and the per-row means of the two; print it."""
    for (row, dn), v in sc.items():
        rows.setdefault(f"{row} {dn} val", []).append(v)
    for row in means:
        means[row].append((sc[(row, "ycor")] + sc[(row, "rugd")]) / 2)
    print(f"seed {seed}: " + ", ".join(f"{r} {d} {v:.3f}" for (r, d), v in sc.items())
          + f" ({time.perf_counter() - t0:.0f} s)", flush=True)


def finish(rows: dict, means: dict) -> None:
    """Print the rows, then each row's mean [min, max] over seeds with the rule's verdict against ``scratch``."""
    print_rows(rows, 20)
    for row, v in means.items():
        print(f"{row:20s} mean {np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]  rule: {verdict(v, means['scratch'])}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
