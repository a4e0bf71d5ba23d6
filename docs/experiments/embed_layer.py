"""Which layer of the trained encoder to cluster (eleventh session; validation only, no training here: it reads the
recipe rows' seed models).

    PYTHONPATH=. .venv/bin/python docs/experiments/embed_layer.py RUNS DATA

RUNS holds RUNS/ycor_default_s<seed>/model for seeds 0-2 (`real_recipe.py row --data ycor --split val --cross
--no-pixels --no-baselines --seeds 0 1 2 --out OUT`: RUNS = OUT/runs, DATA = OUT/data).

The recipe clusters the 64-d output of the projection head (``PatchEncoder.head``, L2-normalised), the vector the
InfoNCE loss was computed on. In contrastive learning the layer before the projection often carries more of what
transfers to new data (SimCLR, Chen et al. 2020, section 4.2: the head discards what the loss does not need). With
12 annotated frames the head may fit their within-frame contrasts and drop cues that hold across places. Each row
embeds the same windows (both views, averaged as the recipe does) at another layer, L2-normalised, and is scored
as every recipe row is: K-means (K = 6) on the YCOR training anchors, argmax cosine, mean per-frame anchor ARI on
the YCOR validation groups and the RUGD validation sequences (RUGD windows scaled to its width).

Rows, declared before any was read (seeds 0, 1, 2; K-means seed = the model's seed):
- ``head``: the recipe (64-d);
- ``fc7``: the feature before the head (``PatchEncoder.features``: second fully connected layer after BatchNorm and
  ReLU, 2048-d at width 0.5);
- ``fc6``: the first fully connected layer after BatchNorm and ReLU (2048-d);
- ``conv5``: the convolutional trunk's output, flattened (128-d at 32 px input, width 0.5).
Rule (the recipe's): a row passes if the mean of its two validation ARIs is at least 0.02 above ``head``'s and each
of its three seed means lies above each of ``head``'s. If several pass, the highest mean wins; a gap under 0.02
between passing rows goes to the one with fewer dimensions (cheaper K-means and distillation).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from offroadlib.data.manifest import load_manifest
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import add_row, print_verdicts, val_aris  # noqa: E402

LAYERS = ("head", "fc7", "fc6", "conv5")


class LayerView(torch.nn.Module):
    """A trained :class:`~offroadlib.method.encoder.PatchEncoder` read at ``layer``: ``(B, C, S, S) -> (B, D)``
    unit rows (``dim`` = D, so :func:`~offroadlib.method.embed.embed_boxes` can use it as an encoder)."""

    def __init__(self, model: torch.nn.Module, layer: str) -> None:
        super().__init__()
        self.model, self.layer = model, layer
        self.in_channels, self.input_size = model.in_channels, model.input_size
        with torch.no_grad():
            self.dim = int(self.eval()(torch.zeros(2, model.in_channels, model.input_size, model.input_size)).shape[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m = self.model
        if self.layer == "head":
            return m(x)
        h = m.conv(x).flatten(1)
        if self.layer == "fc6":
            h = m.fc[:3](h)
        elif self.layer == "fc7":
            h = m.fc(h)
        return F.normalize(h, dim=1)


def score(fn, yc, ru, kseed: int) -> dict[str, float]:
    return val_aris(fn, fit_centres(embed_anchors(fn, yc, "train").features, 6, kseed), yc, ru)


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    rows: dict[str, list[float]] = {}
    means: dict[str, list[float]] = {}
    for s in (0, 1, 2):
        model, cfg = load_model(f"{runs}/ycor_default_s{s}/model")
        for layer in LAYERS:
            view = LayerView(model, layer)
            sc = score(encoder_embed_fn(view, cfg), yc, ru, s)
            add_row(rows, means, layer, sc, f"seed {s} {layer} ({view.dim}-d)")
    print_verdicts(rows, means, "head", 16, 8)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
