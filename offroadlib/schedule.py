"""The optimiser and learning-rate schedule shared by the encoder's training, its pretraining and the dense
student's distillation."""
from __future__ import annotations

import math
from typing import Iterable

import torch

__all__ = ["adam", "cosine_decay"]


def cosine_decay(value: float, step: int, total: int) -> float:
    """``value`` decayed along half a cosine from ``value`` at step 0 to 0 at step ``total`` (held at 0
    after it): ``value * 0.5 * (1 + cos(pi * min(step, total) / total))``.

    Examples:
        >>> [round(cosine_decay(1.0, s, 10), 3) for s in (0, 5, 10, 12)]
        [1.0, 0.5, 0.0, 0.0]
    """
    return value * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / total))


def adam(params: Iterable[torch.nn.Parameter], lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam with the multi-tensor (``foreach``) update on every device. On CPU torch defaults to one
    update per tensor; the multi-tensor one gives the same weights bit for bit (a test trains both) with
    fewer kernel launches, which matters for the short cross-scene trainings of small batches.

    Examples:
        >>> opt = adam([torch.nn.Parameter(torch.zeros(2))], lr=0.1)
        >>> opt.defaults["foreach"]
        True
    """
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, foreach=True)
