"""Validation-only: score trained models on YCOR's validation groups and on RUGD's 12 frames outside its test split.

Why (twenty-first session). The screens' cross-dataset check has been RUGD's validation split: 4 frames of 3
sequences, whose noise exceeds the +0.02 the rule asks (twentieth session: seed 2 gained in 7 of 8 screens, seed 1
lost in 6). Every YCOR-trained row trains on YCOR's training groups only, so RUGD's 8 training-split frames (5 more
sequences: trail, trail-4, trail-10, trail-11, trail-15) are as unseen by it as the 4 validation frames; neither is
RUGD's test split (park-2, trail-6, trail-9, village), which stays unread. ``rugd12`` = RUGD's train + val frames.

No training. Each model's embedding is formed as the variant says; K-means (K = 6) on the YCOR training anchors;
mean per-frame anchor ARI on YCOR val (24 frames) and on rugd12 (12 frames), and on RUGD val alone (4) for
comparison with earlier rows. One line per (seed, variant) in ``OUT/<variant>.jsonl``, in ``real_recipe.py row``'s
shape with ``rugd`` = rugd12 (``rugd_val4`` beside it), so ``confirm_row.py`` reads them.

    PYTHONPATH=. .venv/bin/python docs/experiments/rugd12.py DATA OUT VARIANT LIB_RUNS [LITE_RUNS] --seeds 0 1 2
        [--lib-prefix ycor_frame_bf16-True] [--lite-prefix ycor_frame_backbone-lite0]

Variants: ``pair`` (LIB_RUNS' models as the library embeds them), ``window``, ``frame`` (one half of LIB_RUNS'
models), ``lite_pair`` (LITE_RUNS' models as the library embeds them), ``lite_frame`` (their frame half),
``triple`` (LIB's window and frame network and LITE's frame network), ``frames`` (the two frame networks).

Rule (declared in this file's commit, before any rugd12 score was read): the mean of YCOR val and rugd12 decides.
A variant of seeds 0-2 is a candidate when it gains >= +0.02 over ``pair`` on that mean, every seed gaining; the
candidate with the largest gain is trained on fresh seeds 9-14 (never trained for any row) beside the library on the
same seeds, and passes if ``confirm_row.py`` says so there (mean >= +0.02, 95 % bootstrap interval above 0).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from frame_tta import FrameViews, window_halves  # noqa: E402
from lite0_triple import Joined  # noqa: E402


def main() -> int:
    from offroadlib.data.manifest import load_manifest
    from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.embed import EncoderEmbed, embed_anchors, train_centres
    from offroadlib.method.frame_net import frame_of

    p = argparse.ArgumentParser()
    p.add_argument("data")
    p.add_argument("out")
    p.add_argument("variant", choices=("pair", "window", "frame", "lite_pair", "lite_frame", "triple", "frames"))
    p.add_argument("lib")
    p.add_argument("lite", nargs="?")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--lib-prefix", default="ycor_frame_bf16-True")
    p.add_argument("--lite-prefix", default="ycor_frame_backbone-lite0")
    a = p.parse_args()
    data, out = Path(a.data), Path(a.out)
    ycor, rugd = (load_manifest(data / "grouped" / n / "manifest.yaml") for n in ("ycor", "rugd"))
    r12 = [f for f in rugd.frames if f.split in ("train", "val") and f.anchors]
    r4 = [f for f in r12 if f.split == "val"]
    out.mkdir(parents=True, exist_ok=True)
    for seed in a.seeds:
        lib = a.lite if a.variant.startswith("lite_") else a.lib
        prefix = a.lite_prefix if a.variant.startswith("lite_") else a.lib_prefix
        model, cfg = load_model(Path(lib) / f"{prefix}_s{seed}" / "model")
        frame = FrameViews(frame_of(model), (512,), False)
        if a.variant in ("triple", "frames"):
            lmodel, _ = load_model(Path(a.lite) / f"{a.lite_prefix}_s{seed}" / "model")
            lframe = FrameViews(frame_of(lmodel), (512,), False)
        windows = window_halves(model, cfg, ycor, rugd)
        fns = {}
        for name, m in (("ycor", ycor), ("rugd", rugd)):
            win = windows[name]
            if a.variant in ("pair", "lite_pair"):
                fns[name] = embed_at_width(EncoderEmbed(model, cfg), m.calibration.width, ycor.calibration.width)
            elif a.variant == "window":
                fns[name] = win
            elif a.variant in ("frame", "lite_frame"):
                fns[name] = Joined([frame], win.fg_size)
            else:
                fns[name] = Joined([win, frame, lframe] if a.variant == "triple" else [frame, lframe], win.fg_size)
        centres, _ = train_centres(fns["ycor"], ycor, 6, seed)
        sc = {}
        for key, m, frames in (("ycor", ycor, None), ("rugd", rugd, r12), ("rugd_val4", rugd, r4)):
            anchors = embed_anchors(fns["ycor" if key == "ycor" else "rugd"], m, "val" if frames is None else None,
                                    frames=frames)
            s = anchor_scores(anchors, centres)
            sc[key] = {"accuracy": s["accuracy"], "ari": s["ari"], "n_frames": s["n_frames"]}
        line = {"data": "ycor", "split": "val", "seed": seed, "variant": a.variant, "rugd": "train+val (12 frames)",
                "scores": {"ours": sc}}
        print(json.dumps(line), flush=True)
        with open(out / f"{a.variant}.jsonl", "a") as f:
            f.write(json.dumps(line) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
