"""The weight average of the encoder (EMA, its momentum warm-up): the model the run saves."""
from __future__ import annotations

import copy

import torch

from .encoder import UnitEncoder

__all__ = ["ema_copy", "ema_momentum", "ema_update"]


def ema_copy(model: UnitEncoder) -> UnitEncoder:
    ema = copy.deepcopy(model)
    for p in ema.parameters():
        p.requires_grad_(False)
    return ema


def ema_momentum(ema: float, step: int) -> float:
    """Momentum of the weight average after optimiser step ``step`` (0-based): ``min(ema, (1 + t) / (10 + t))``
    (the warm-up of TensorFlow's ``ExponentialMovingAverage``), so that a short run is not averaged
    towards its random initial weights.

    Examples:
        >>> [round(ema_momentum(0.995, t), 3) for t in (0, 90, 5000)]
        [0.1, 0.91, 0.995]
    """
    return min(float(ema), (1.0 + step) / (10.0 + step))


@torch.no_grad()
def ema_update(ema: UnitEncoder, model: UnitEncoder, momentum: float) -> None:
    """``ema <- momentum * ema + (1 - momentum) * model`` for the weights; BatchNorm statistics copied."""
    e, m = list(ema.parameters()), list(model.parameters())
    torch._foreach_mul_(e, momentum)
    torch._foreach_add_(e, m, alpha=1.0 - momentum)
    for be, bm in zip(ema.buffers(), model.buffers()):
        be.copy_(bm)
