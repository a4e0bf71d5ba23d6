"""K-means centres fitted with the drive's unlabelled frames too (eleventh session; validation only, no training here:
it reads the recipe rows' seed models).

    PYTHONPATH=. .venv/bin/python docs/experiments/centres_from_drive.py RUNS DATA

RUNS holds RUNS/ycor_default_s<seed>/model for seeds 0-2, DATA the prepared manifests (`real_recipe.py row ... --out
OUT`: RUNS = OUT/runs, DATA = OUT/data).

The recipe fits its K = 6 centres on the 240 anchors of the 12 annotated training frames. A user has the other frames
of the drive as well (60 unlabelled YCOR training frames here), and the probes put much of the gap in placing each
frame's classes on the global centres (per-frame oracle 0.62 against 0.49 on YCOR validation). Centres fitted on many
more windows of the drive might sit where the drive's surfaces are. Windows of unlabelled frames are drawn uniformly
in the bottom half of the frame (the part the paper segments; the annotator's clicks also favour it), 20 a frame (the
annotated frames' density), clip-sized windows kept inside the frame, seeded by numpy's generator with seed 0 for
every model. Scoring is every recipe row's: argmax cosine on the YCOR validation groups and the RUGD validation
sequences (RUGD windows scaled to its width), mean per-frame anchor ARI.

Rows, declared before any was read (seeds 0, 1, 2; K-means seed = the model's seed):
- ``anchors``: the recipe (K-means on the training anchors);
- ``anchors+drive``: the training anchors and 20 bottom-half windows of each of the 60 unlabelled training frames;
- ``drive``: 20 bottom-half windows of each of the 72 training frames, no anchors.
Rule (the recipe's): a row passes if the mean of its two validation ARIs is at least 0.02 above ``anchors``' and each of
its three seed means lies above each of ``anchors``'. If both pass, the higher mean wins (a gap under 0.02 goes to
``anchors+drive``, which keeps the user's clicks).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from offroadlib.data.manifest import load_manifest
from offroadlib.data.splits import frames_of
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import add_row, print_verdicts, val_aris  # noqa: E402

PER_FRAME = 20


def drive_windows(fn, m, frames, clip: float) -> np.ndarray:
    """``(20 * len(frames), D)`` features of uniform bottom-half windows of ``frames`` (numpy seed 0)."""
    rng = np.random.default_rng(0)
    w, h = m.calibration.image_size
    half = clip / 2
    out = []
    for f in frames:  # one embedding call per frame, its 20 windows batched
        c = np.c_[rng.uniform(half, w - half, PER_FRAME), rng.uniform(max(h / 2, half), h - half, PER_FRAME)]
        out.append(np.asarray(fn(m.load_image(f), c.astype(np.float32)), np.float32))
    return np.concatenate(out)


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    train = frames_of(yc, "train")
    unlabelled = [f for f in train if not f.anchors]
    print(f"{len(train)} training frames, {len(unlabelled)} of them unlabelled", flush=True)
    rows: dict[str, list[float]] = {}
    means: dict[str, list[float]] = {}
    for s in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{s}/model")
        fn = encoder_embed_fn(model, cfg)
        anchors = embed_anchors(fn, yc, "train").features
        feats = {"anchors": anchors,
                 "anchors+drive": np.concatenate([anchors, drive_windows(fn, yc, unlabelled, cfg.fg_size)]),
                 "drive": drive_windows(fn, yc, train, cfg.fg_size)}
        for name, x in feats.items():
            sc = val_aris(fn, fit_centres(x, 6, s), yc, ru)
            add_row(rows, means, name, sc, f"seed {s} {name} ({len(x)} windows)")
    print_verdicts(rows, means, "anchors", 20, 14)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
