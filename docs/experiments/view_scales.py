"""Validation-only: test-time clip views (``EncoderConfig.view_scales``) of already trained recipe models.

No training: each seed's model of a real-profile run is loaded, its config given other ``view_scales``
(and, for ``flip`` rows, a horizontally mirrored view too), K-means (K = 6) fitted on the YCOR training
anchors, anchor R / ARI scored on YCOR's validation groups and RUGD's validation sequences. One JSON line
per (seed, variant) on stdout. Test frames are never read.

    PYTHONPATH=. .venv/bin/python docs/experiments/view_scales.py RUN DATA > rows.jsonl
    PYTHONPATH=. .venv/bin/python docs/experiments/view_scales.py --table rows.jsonl

RUN: a real-profile run folder (its seed models: ``model/`` for seed 0, ``models/seed<N>/``); DATA: its
prepared data folder (``data_real/real/grouped``).
"""
from __future__ import annotations

import dataclasses
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

VARIANTS = {  # name: (mirrored view too, clip scales)
    "one view (the paper's)": (False, (1.0,)),
    "flip": (True, (1.0,)),
    "1, 1.5": (False, (1.0, 1.5)),
    "0.75, 1": (False, (0.75, 1.0)),
    "flip + 1, 1.5": (True, (1.0, 1.5)),
    "1.5 only": (False, (1.5,)),
    "1, 2": (False, (1.0, 2.0)),
    "1, 1.5, 2": (False, (1.0, 1.5, 2.0)),
    "0.75, 1, 1.5": (False, (0.75, 1.0, 1.5)),
}


class Flipped:
    """An embed function averaged with its horizontally mirrored view (mirror image and centres)."""

    def __init__(self, fn):
        self.fn, self.fg_size = fn, fn.fg_size

    def __call__(self, image, centers):
        c = np.array(centers, np.float32)
        c[:, 0] = image.shape[1] - 1 - c[:, 0]
        z = self.fn(image, centers) + self.fn(np.ascontiguousarray(image[:, ::-1]), c)
        return (z / np.linalg.norm(z, axis=1, keepdims=True)).astype(np.float32)


def rows(run: Path, data: Path):
    from offroadlib.data.manifest import load_manifest
    from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.embed import EncoderEmbed, embed_anchors, train_centres

    ycor, rugd = (load_manifest(data / n / "manifest.yaml") for n in ("ycor", "rugd"))
    dirs = {0: run / "model", **{int(p.name[4:]): p for p in sorted((run / "models").glob("seed*"))}}
    for seed, d in sorted(dirs.items()):
        model, cfg = load_model(d)
        for name, (flip, scales) in VARIANTS.items():
            c = dataclasses.replace(cfg, view_scales=scales)

            def fn_for(m):
                fn = embed_at_width(EncoderEmbed(model, c), m.calibration.width, ycor.calibration.width)
                return Flipped(fn) if flip else fn

            centres, _ = train_centres(fn_for(ycor), ycor, 6, 0)
            out = {"seed": seed, "variant": name}
            for key, m in (("ycor_val", ycor), ("rugd_val", rugd)):
                s = anchor_scores(embed_anchors(fn_for(m), m, "val"), centres)
                out[key] = {"ari": s["ari"], "r": s["accuracy"]}
            print(json.dumps(out), flush=True)


def table(path: str) -> None:
    d = defaultdict(lambda: defaultdict(list))
    for line in open(path):
        r = json.loads(line)
        for k in ("ycor_val", "rugd_val"):
            d[r["variant"]][k].append(r[k]["ari"])
        d[r["variant"]]["seeds"].append(r["seed"])
    rng = lambda v: f"{np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]"  # noqa: E731
    print("| views | seeds | YCOR val ARI [min, max] | RUGD val ARI [min, max] | mean val ARI |")
    print("|---|---|---|---|---|")
    for name, v in d.items():
        print(f"| {name} | {', '.join(map(str, v['seeds']))} | {rng(v['ycor_val'])} | {rng(v['rugd_val'])} | "
              f"{(np.mean(v['ycor_val']) + np.mean(v['rugd_val'])) / 2:.3f} |")


if __name__ == "__main__":
    if sys.argv[1] == "--table":
        table(sys.argv[2])
    else:
        rows(Path(sys.argv[1]), Path(sys.argv[2]))
