"""Label-free changes at embedding time, on the recipe's seed models (sixteenth session; validation only, no training).

    PYTHONPATH=. .venv/bin/python docs/experiments/region_pooling.py RUNS DATA [--rows ROW ...] [--log ROWS.jsonl]
    PYTHONPATH=. .venv/bin/python docs/experiments/region_pooling.py --table ROWS.jsonl

RUNS / DATA as for feature_limits.py (RUNS/ycor_default_s<seed>/model from `real_recipe.py row --data ycor --split val
--seeds 0 1 2 --out OUT`: RUNS = OUT/runs, DATA = OUT/data). Every row embeds the YCOR training anchors the same way
as the scored ones, fits K = 6 centres on them (K-means, as the recipe does) and scores the YCOR validation groups and
the RUGD validation sequences (RUGD windows scaled to its width) by mean per-frame anchor ARI.

Why. The ninth session's error modes (docs/experiments/error_modes.py): on YCOR validation same-class anchors split
over two clusters more often than different classes merge, and split pairs lie farther apart in the frame; the features
follow the light, shade and distance that drift across one surface. No change in training has kept a surface together.
Two label-free changes at embedding time, which any user's frame allows (they read only the frame being embedded):

- ``region``: the frame is cut into regions along its colour edges (scikit-image's Felzenszwalb graph segmentation or
  SLIC, through ``offroadlib.inference.refine.superpixels``, on the frame resized to 512 px width). A grid of windows
  at half the clip's stride covers the whole frame; a region's feature is the renormalised mean of the unit
  embeddings of the grid windows whose centres lie in it. An anchor's feature is ``normalize(own + lam * region)``
  (its own embedding alone where its region holds no grid window). A graph segmentation follows a surface through a
  gradual change of light, so two anchors of one trail or one field move towards one point.
- ``flip4``: test-time flips. The window is embedded as it is, mirrored left-right, upside down and both (the
  training's own flips: hflip 0.5, vflip 0.5), and the four unit embeddings are averaged and renormalised. A
  mirrored window of the frame is the window of the mirrored frame at the mirrored centre, so the library's embed
  function is called on flipped frames.

Rows, declared before any was read (seeds 0, 1, 2 of the recipe):

| row | what |
|---|---|
| none | the recipe's embedding (must reproduce the recipe row: YCOR 0.487, RUGD 0.686, mean 0.586) |
| fz300 | region, Felzenszwalb scale 300, lam 1 |
| fz1000 | region, Felzenszwalb scale 1000, lam 1 |
| slic48 | region, SLIC 48 segments, compactness 10, lam 1 |
| flip4 | test-time flips |

The rule is the recipe's (docs/experiments/README.md, ``recipe_table.verdict``): a row passes only if the mean of its
two validation ARIs is at least 0.02 above the ``none`` row's and every seed's mean lies above every seed's mean of
``none``. Of rows that pass, the highest mean. No test split is read here.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from skimage.transform import resize

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.inference.refine import superpixels
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from recipe_table import verdict  # noqa: E402

ROWS = {"none": None, "fz300": ("felzenszwalb", {"scale": 300.0}, 1.0),
        "fz1000": ("felzenszwalb", {"scale": 1000.0}, 1.0),
        "slic48": ("slic", {"n_segments": 48, "compactness": 10.0}, 1.0), "flip4": "flip4"}
WORK_WIDTH = 512


class RegionPooled:
    """EmbedFn: each window's unit embedding plus ``lam`` x its region's mean embedding, renormalised."""

    def __init__(self, fn, method: str, params: dict, lam: float) -> None:
        self.fn, self.method, self.params, self.lam = fn, method, params, float(lam)

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        s = max(4.0, self.fn.fg_size / 2.0)
        gx, gy = np.meshgrid(np.arange(s / 2, w, s), np.arange(s / 2, h, s))
        grid = np.stack([gx.ravel(), gy.ravel()], 1).astype(np.float32)  # (G, 2)
        c = np.asarray(centers, np.float32)
        z = self.fn(image, np.concatenate([c, grid]))
        za, zg = z[:len(c)], z[len(c):]
        f = WORK_WIDTH / w
        small = (resize(image, (max(1, round(h * f)), WORK_WIDTH), anti_aliasing=True) * 255).round().astype(np.uint8)
        seg = superpixels(small, self.method, **self.params)
        sh, sw = seg.shape

        def region_of(p: np.ndarray) -> np.ndarray:
            xi = np.clip((p[:, 0] * f).astype(int), 0, sw - 1)
            yi = np.clip((p[:, 1] * f).astype(int), 0, sh - 1)
            return seg[yi, xi]

        rg, ra = region_of(grid), region_of(c)
        acc = np.zeros((int(seg.max()) + 1, z.shape[1]), np.float64)
        np.add.at(acc, rg, zg)  # summed unit embeddings per region (S, D)
        reg = normalize_rows(acc[ra])  # zero rows where a region holds no grid window
        return normalize_rows(za + self.lam * reg)


class Flip4:
    """EmbedFn: the mean unit embedding of the window, mirrored left-right, upside down and both."""

    def __init__(self, fn) -> None:
        self.fn = fn

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        c = np.asarray(centers, np.float32)
        return normalize_rows(sum(
            self.fn(np.ascontiguousarray(image[::-1 if fy else 1, ::-1 if fx else 1]),
                    np.stack([w - c[:, 0] if fx else c[:, 0], h - c[:, 1] if fy else c[:, 1]], 1)).astype(np.float64)
            for fx in (False, True) for fy in (False, True)))


def wrap(fn, row: str):
    spec = ROWS[row]
    if spec is None:
        return fn
    if spec == "flip4":
        return Flip4(fn)
    return RegionPooled(fn, *spec)


TABLE_HEAD = "| row | YCOR val ARI | RUGD val ARI | mean [min, max] | rule |\n|---|---|---|---|---|"


def table_line(name: str, by_seed: dict[int, list[float]], rule) -> str:
    """One markdown row: a row's per-seed ``[ycor, rugd]`` ARIs as means [min, max], and ``rule(seed means)``."""
    v = np.asarray([by_seed[s] for s in sorted(by_seed)])
    m = v.mean(1)
    return (f"| {name} | {v[:, 0].mean():.3f} [{v[:, 0].min():.3f}, {v[:, 0].max():.3f}] | {v[:, 1].mean():.3f} "
            f"[{v[:, 1].min():.3f}, {v[:, 1].max():.3f}] | {m.mean():.3f} [{m.min():.3f}, {m.max():.3f}] | "
            f"{rule(list(m))} |")


def table(path: str) -> int:
    rows: dict[str, dict[int, list[float]]] = {}
    for line in Path(path).read_text().splitlines():
        r = json.loads(line)
        rows.setdefault(r["row"], {})[r["seed"]] = [r["ycor_val_ari"], r["rugd_val_ari"]]
    base = [float(np.mean(v)) for _, v in sorted(rows.get("none", {}).items())]
    print(TABLE_HEAD)
    for name, by_seed in rows.items():
        print(table_line(name, by_seed, lambda m: verdict(m, base) if name != "none" else "-"))
    return 0


def parse(default_log: str, rows: tuple[str, ...] = ()) -> argparse.Namespace:
    """The command line this script and pca_rows.py share: RUNS DATA [--rows] [--seeds] [--log] [--table]."""
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="?")
    p.add_argument("data", nargs="?")
    if rows:
        p.add_argument("--rows", nargs="+", default=list(rows), choices=list(rows))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--log", default=default_log)
    p.add_argument("--table")
    return p.parse_args()


def validation_sets(data: str):
    """``(ycor, rugd, ycor width)``: the grouped manifests of ``real_recipe.py``'s data folder."""
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    return yc, load_manifest(f"{data}/grouped/rugd/manifest.yaml"), yc.calibration.width


def run(default_log: str, score_seed, rows: tuple[str, ...] = ()) -> int:
    """The driver this script and pca_rows.py share: ``score_seed(args, seed, embed_fn, ycor, rugd, ycor width)``
    yields one record per row; each is printed and appended to ``--log``, then the table is printed."""
    a = parse(default_log, rows)
    if a.table:
        return table(a.table)
    yc, ru, tw = validation_sets(a.data)
    with open(a.log, "a") as log:
        for seed in a.seeds:
            model, cfg = load_model(f"{a.runs}/ycor_default_s{seed}/model")
            for rec in score_seed(a, seed, encoder_embed_fn(model, cfg), yc, ru, tw):
                print(json.dumps(rec), flush=True)
                log.write(json.dumps(rec) + "\n")
                log.flush()
    return table(a.log)


def score_seed(a, seed: int, fn, yc, ru, tw):
    for row in a.rows:
        t0 = time.perf_counter()
        tr = embed_anchors(wrap(fn, row), yc, "train")
        c = fit_centres(tr.features, 6, seed)
        sc = [anchor_scores(embed_anchors(wrap(embed_at_width(fn, m.calibration.width, tw), row), m, "val"),
                            c)["ari"] for m in (yc, ru)]
        yield {"row": row, "seed": seed, "ycor_val_ari": sc[0], "rugd_val_ari": sc[1],
               "ycor_train_ari": anchor_scores(tr, c)["ari"], "seconds": time.perf_counter() - t0}


def main() -> int:
    return run("region_rows_16.jsonl", score_seed, tuple(ROWS))


if __name__ == "__main__":
    sys.exit(main())
