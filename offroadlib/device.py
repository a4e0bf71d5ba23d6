"""Device selection: CPU by default, CUDA when present and asked for with ``"auto"``."""
from __future__ import annotations

import torch

__all__ = ["resolve_device"]


def resolve_device(device: str | torch.device | None = "auto") -> torch.device:
    """``"auto"`` -> cuda when available else cpu; anything else is passed to ``torch.device``.

    Examples:
        >>> resolve_device("cpu").type
        'cpu'
    """
    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)
