"""Validation rows of the real recipe on colour-normalised frames (a prototype, ninth session; not a library
feature unless it passes the rule of docs/experiments/README.md).

Why: the probes say the features separate a frame's classes far better than they place them on the same global
centres (per-frame oracle K-means 0.62 against 0.49 for the K = 6 training centres, YCOR val), and the rows say
colour is the cue the recipe lives on (colour jitter off was its largest gain). Jitter changes each clip's colours
on its own, so it also destroys the contrast between a query and its negatives. A per-frame normalisation does the
opposite: one transform for the whole frame keeps every within-frame contrast and removes the frame's own
illumination and colour cast, at training and at inference alike. Two normalisations, declared before either
row was read:

- ``greyworld``: each channel scaled so that its frame mean equals the frame's mean over channels (the grey-world
  white balance); brightness and contrast kept;
- ``standardise``: each channel shifted and scaled to mean 0.45 and standard deviation 0.22 (of 255) over the
  frame; white balance, brightness and contrast all removed.

Every YCOR and RUGD frame is written normalised (lossless PNG) under OUT/<norm>/, with the same anchors, splits
and masks; then the recipe row runs unchanged (`real_recipe.run_row`: train on the YCOR training anchors, K = 6
K-means on them, per-frame ARI on the YCOR validation groups and the RUGD validation sequences), 3 seeds.
Rule (unchanged): a row passes if its mean of the two validation ARIs is at least 0.02 above the recipe's row
of the same machine, and each of its seeds' means lies above every one of the recipe's.

    PYTHONPATH=. .venv/bin/python docs/experiments/frame_colour_norm.py OUT [NORM ...]
"""
from __future__ import annotations

import copy
import shutil
import sys
from pathlib import Path

import numpy as np

from offroadlib.data.manifest import load_manifest, save_manifest
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
from real_recipe import manifests, run_row  # noqa: E402


def normalise(img: np.ndarray, how: str) -> np.ndarray:
    """``(H, W, 3)`` uint8 -> the same frame normalised as a whole (one transform for every pixel)."""
    x = img.astype(np.float32) / 255.0
    mean = x.reshape(-1, 3).mean(0)
    if how == "greyworld":
        x = x * (mean.mean() / np.maximum(mean, 1e-3))
    elif how == "standardise":
        std = x.reshape(-1, 3).std(0)
        x = (x - mean) / np.maximum(std, 1e-3) * 0.22 + 0.45
    else:
        raise SystemExit(f"unknown normalisation {how}")
    return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)


def normalised_manifest(m, out: Path, how: str):
    """A copy of manifest ``m`` whose images are the normalised frames, written under ``out``."""
    new = copy.deepcopy(m)
    for d in ("images", "masks"):
        (out / d).mkdir(parents=True, exist_ok=True)
    for f, g in zip(m.frames, new.frames):
        p = out / "images" / f"{f.id}.png"
        if not p.exists():
            tmp = p.with_suffix(".tmp.png")
            Image.fromarray(normalise(m.load_image(f), how)).save(tmp)
            tmp.replace(p)
        g.image = f"images/{p.name}"
        if f.mask:  # the masks as they are (copied: the manifest refuses links that leave its folder)
            src = m.resolve(f.mask)
            if not (out / "masks" / src.name).exists():
                shutil.copyfile(src, out / "masks" / src.name)
            g.mask = f"masks/{src.name}"
    save_manifest(new, out / "manifest.yaml")
    return load_manifest(out / "manifest.yaml")


def main(out: Path, norms: list[str]) -> int:
    ms = manifests("../shared/data", out)
    log = open(out / "rows.jsonl", "a")
    for how in norms:
        nm = {k: normalised_manifest(m, out / how / k, how) for k, m in ms.items()}
        run_row(nm, "ycor", "val", [0, 1, 2], {}, out / how, pixels=False, baselines=False, cross=True, log=log,
                extra={"frame_norm": how})
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), sys.argv[2:] or ["greyworld", "standardise"]))
