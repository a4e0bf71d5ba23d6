"""Validation-only probe: frozen ImageNet features (EfficientNet-Lite0) at the anchors, alone and beside the window.

No training. ``offroadlib.method.lite0`` with its ImageNet weights reads each frame resized to a width (512 px, as
the frame network does, or 768); a point's feature is the stride-8 map (``s8``), the stride-16 map (``s16``), or the
four maps of strides 4-32 each read bilinearly and unit, side by side / 2 (``cat``). K-means (K = 6) on the YCOR
training anchors, the mean per-frame anchor ARI on YCOR's validation groups and RUGD's validation sequences, as every
recipe row. ``pair_cat`` is the library's window half (the seed's pair model) with ``cat`` as its frame half, in
place of the seed's own frame network; ``pair`` is the library's pair (must equal ``frame_bf16_rows_19.jsonl``).
Test frames are never read.

    PYTHONPATH=. .venv/bin/python docs/experiments/lite0_probe.py RUNS DATA OUT [SEED ...] [--variants ...]

RUNS / DATA: as ``frame_tta.py`` (``runs/fbf16/runs``, ``runs/fbf16/data``; model prefix ``ycor_frame_bf16-True``).

Why (twenty-first session, declared in this file's commit before any row was read): twenty sessions of changes to
networks trained from scratch on the drive stayed near 0.55 YCOR validation ARI, and a from-scratch network trained
on dense masks reached only 0.66; features learnt on ImageNet are the field's usual answer to few labelled frames
and to unseen places. A probe: its rows choose nothing in the library. What it decides is only whether the
fine-tuned backbone (``FrameConfig.backbone: lite0``) is worth its screen, which has its own declared rule.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from frame_tta import FrameViews, Pair, score_row, window_halves  # noqa: E402

VARIANTS = {"s8": ((1,), 512), "s16": ((2,), 512), "cat": ((0, 1, 2, 3), 512), "cat768": ((0, 1, 2, 3), 768),
            "pair": None, "pair_cat": ((0, 1, 2, 3), 512)}


class LiteViews:
    """Frozen Lite0 features at points: the chosen maps read bilinearly, each unit, side by side, renormalised."""

    def __init__(self, net, taps, width):
        self.net, self.taps, self.width, self.key, self.maps = net.eval(), taps, width, None, None

    @torch.no_grad()
    def __call__(self, image, centers):
        from offroadlib.method.frame_net import frame_input, sample_points
        from offroadlib.method.patches import image_key

        x = frame_input(image, self.width)
        if self.key != image_key(image):
            self.key, self.maps = image_key(image), self.net.features(x)
        p = torch.as_tensor(np.asarray(centers, np.float32).reshape(-1, 2) * (x.shape[-1] / image.shape[1]))
        z = np.concatenate([sample_points(self.maps[t], p, x.shape[-2:]).numpy() for t in self.taps], 1)
        return (z / np.sqrt(len(self.taps))).astype(np.float32)


def rows(runs: Path, data: Path, out: Path, seeds, variants=None, prefix="ycor_frame_bf16-True") -> None:
    from offroadlib.data.manifest import load_manifest
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.frame_net import frame_of
    from offroadlib.method.lite0 import Lite0, load_imagenet

    lite = Lite0().eval()
    digest = load_imagenet(lite)
    ycor, rugd = (load_manifest(data / "grouped" / n / "manifest.yaml") for n in ("ycor", "rugd"))
    out.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        model, cfg = load_model(runs / f"{prefix}_s{seed}" / "model")
        net = frame_of(model)
        windows = window_halves(model, cfg, ycor, rugd)
        for variant, spec in VARIANTS.items():
            if variants and variant not in variants:
                continue
            if variant == "pair":
                fns = {k: Pair(w, FrameViews(net, (512,), False), 0.5) for k, w in windows.items()}
                fit = Pair(windows["ycor"], FrameViews(net, (512,), False), 0.5)
            elif variant.startswith("pair_"):
                fns = {k: Pair(w, LiteViews(lite, *spec), 0.5) for k, w in windows.items()}
                fit = Pair(windows["ycor"], LiteViews(lite, *spec), 0.5)
            else:
                fns = {k: LiteViews(lite, *spec) for k in windows}
                fit = LiteViews(lite, *spec)
            for f in (fit, *fns.values()):
                f.fg_size = windows["ycor"].fg_size
            score_row(fns, fit, ycor, rugd, seed, variant, out, weights=digest)


if __name__ == "__main__":
    args = sys.argv[1:]
    chosen = None
    if "--variants" in args:
        i = args.index("--variants")
        chosen, args = args[i + 1:], args[:i]
    rows(Path(args[0]), Path(args[1]), Path(args[2]), [int(s) for s in args[3:]] or [0, 1, 2], chosen)
