"""Learning-rate schedules shared by the encoder's training and the dense student's distillation."""
from __future__ import annotations

import math

__all__ = ["cosine_decay"]


def cosine_decay(value: float, step: int, total: int) -> float:
    """``value`` decayed along half a cosine from ``value`` at step 0 to 0 at step ``total`` (held at 0
    after it): ``value * 0.5 * (1 + cos(pi * min(step, total) / total))``.

    Examples:
        >>> [round(cosine_decay(1.0, s, 10), 3) for s in (0, 5, 10, 12)]
        [1.0, 0.5, 0.0, 0.0]
    """
    return value * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / total))
