"""Prototypes of encoder and optimiser changes that are not in the library, run as recipe rows (validation only).

The named change is patched into the encoder classes of this process only, then ``real_recipe.py`` runs with the
remaining arguments, so training, saving, loading and scoring all see the changed encoder. Give each prototype its
own ``--out``: the rows and run folders it writes are named as the recipe's own (``sets`` is empty).

    PYTHONPATH=. .venv/bin/python docs/experiments/encoder_prototypes.py lab row --data ycor --split val --cross \\
        --no-pixels --no-baselines --seeds 0 1 2 --out runs/proto_lab

Prototypes:
- ``lab``: each half of the 6-channel window (foreground, background) goes from RGB in [0, 1] to CIE Lab
  (kornia), scaled to about [-1, 1] (``L / 50 - 1``, ``a / 100``, ``b / 100``), before the first layer.
- ``dropout``: dropout (p 0.5) on the last hidden layer, before the projection (after the last BatchNorm, so that
  no BatchNorm sees the train / eval shift of dropout). No parameter is added: the initial weights are the recipe's.
- ``lab+dropout``: both.
- ``sgd``: the authors' optimiser instead of Adam (METHOD.md: SGD, momentum 0.9, weight decay 1e-4; the learning
  rate is the recipe's ``lr``, so give ``--set lr=0.1`` for theirs), on the recipe's cosine schedule and weight
  average. Only the anchor training's optimiser changes (``offroadlib.method.train``'s ``adam``).
"""
from __future__ import annotations

import runpy
import sys
from pathlib import Path

import torch
import torch.nn as nn


def patch_lab() -> None:
    import kornia

    from offroadlib.method.encoder import UnitEncoder

    def features(self, x: torch.Tensor) -> torch.Tensor:
        self._check(x)
        halves = []
        for h in x.float().split(3, dim=1):  # (B, 3, S, S) each
            lab = kornia.color.rgb_to_lab(h.clamp(0, 1))
            halves.append(torch.cat([lab[:, :1] / 50.0 - 1.0, lab[:, 1:] / 100.0], 1))
        return self.fc(self.conv(torch.cat(halves, 1).to(x.dtype)).flatten(1))

    UnitEncoder.features = features


def patch_dropout(p: float = 0.5) -> None:
    from offroadlib.method.encoder import PatchEncoder

    init = PatchEncoder.__init__

    def __init__(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self.fc = nn.Sequential(*self.fc, nn.Dropout(p))  # the same modules (weights), dropout appended

    PatchEncoder.__init__ = __init__


def patch_sgd(momentum: float = 0.9, decay: float = 1e-4) -> None:
    import offroadlib.method.train as train

    def sgd(params, lr: float, weight_decay: float = 0.0) -> torch.optim.Optimizer:  # the recipe's 0 is replaced
        return torch.optim.SGD(params, lr=lr, momentum=momentum, weight_decay=decay, foreach=True)

    train.adam = sgd


PATCHES = {"sgd": patch_sgd, "lab": patch_lab, "dropout": patch_dropout,
           "lab+dropout": lambda: (patch_lab(), patch_dropout())}

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in PATCHES:
        sys.exit(f"usage: encoder_prototypes.py {{{','.join(PATCHES)}}} REAL_RECIPE_ARGS...")
    PATCHES[sys.argv[1]]()
    script = Path(__file__).with_name("real_recipe.py")
    sys.argv = [str(script)] + sys.argv[2:]
    runpy.run_path(str(script), run_name="__main__")
