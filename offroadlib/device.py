"""Device selection: CPU by default, CUDA when present and asked for with ``"auto"``."""
from __future__ import annotations

import torch

from .errors import OffroadError

__all__ = ["resolve_device"]


def resolve_device(device: str | torch.device | None = "auto") -> torch.device:
    """``"auto"`` -> cuda when available else cpu; anything else is passed to ``torch.device``.

    Raises:
        OffroadError: an unknown device string, or CUDA asked for where there is none.

    Examples:
        >>> resolve_device("cpu").type
        'cpu'
    """
    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise OffroadError(f"field 'device': unknown device {device!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OffroadError(f"field 'device': {device!r} asked for, but CUDA is not available here (use auto or cpu)")
    return dev
