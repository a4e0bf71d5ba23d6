"""Validation-only: the window, the scratch frame network and the lite0 frame network together (no training).

Each seed's library model (``runs/fbf16/runs/ycor_frame_bf16-True_s<N>``: windows + scratch frame network) and its
lite0 row model (``runs/lite0/runs/ycor_frame_backbone-lite0_s<N>``: the same windows, bit for bit, as the seed and
data are the same, + a lite0 frame network) are loaded. Variants (declared in this file's commit, before any was
read; the halves alone had been read, see the README):
- ``triple``: the three unit embeddings side by side / sqrt(3) (unit; its cosine the mean of the three).
- ``frames``: the two frame networks' unit embeddings side by side / sqrt(2) (no window).
K-means (K = 6) on the YCOR training anchors, the mean per-frame anchor ARI on YCOR's validation groups and RUGD's
validation sequences; rows in ``OUT/<variant>.jsonl`` in ``real_recipe.py row``'s shape (``confirm_row.py`` reads
them). Rule: the screen's (>= +0.02 over the library's pair on seeds 0-2, every seed gaining), then seeds 9-14.

    PYTHONPATH=. .venv/bin/python docs/experiments/lite0_triple.py LIB_RUNS LITE_RUNS DATA OUT [SEED ...]
        [--prefix ycor_frame_backbone-lite0]  (the lite0 models' folder prefix)
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from frame_tta import FrameViews, score_row, window_halves  # noqa: E402


class Joined:
    """Unit embeddings of several functions side by side, divided by sqrt(count): unit length."""

    def __init__(self, parts, fg_size):
        self.parts, self.fg_size = parts, fg_size

    def __call__(self, image, centers):
        zs = [p(image, centers) for p in self.parts]
        zs = [z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12) for z in zs]
        return (np.concatenate(zs, 1) / np.sqrt(len(zs))).astype(np.float32)


def rows(lib: Path, lite: Path, data: Path, out: Path, seeds, prefix: str = "ycor_frame_backbone-lite0") -> None:
    from offroadlib.data.manifest import load_manifest
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.frame_net import frame_of

    ycor, rugd = (load_manifest(data / "grouped" / n / "manifest.yaml") for n in ("ycor", "rugd"))
    out.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        model, cfg = load_model(lib / f"ycor_frame_bf16-True_s{seed}" / "model")
        lmodel, _ = load_model(lite / f"{prefix}_s{seed}" / "model")
        scratch, l0 = FrameViews(frame_of(model), (512,), False), FrameViews(frame_of(lmodel), (512,), False)
        windows = window_halves(model, cfg, ycor, rugd)
        fg = windows["ycor"].fg_size
        for variant in ("triple", "frames"):
            fns = {k: Joined([w, scratch, l0] if variant == "triple" else [scratch, l0], fg)
                   for k, w in windows.items()}
            score_row(fns, fns["ycor"], ycor, rugd, seed, variant, out)


if __name__ == "__main__":
    a = sys.argv[1:]
    kw = {}
    if "--prefix" in a:
        i = a.index("--prefix")
        kw["prefix"], a = a[i + 1], a[:i] + a[i + 2:]
    rows(Path(a[0]), Path(a[1]), Path(a[2]), Path(a[3]), [int(s) for s in a[4:]] or [0, 1, 2], **kw)
