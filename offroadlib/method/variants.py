"""The paper's five model variants (Table II) as named training configs.

| name | augmentation | background |
|---|---|---|
| base | no | none (3-channel input) |
| base_DA | yes | none |
| BG192 | yes | 3x the clip (192 px around a 64 px clip at 1920 px wide) |
| BG256 | yes | 4x (256 px) |
| BG320 | yes | 5x (320 px) |
"""
from __future__ import annotations

from typing import Any

from ..errors import OffroadError
from ..config import TrainConfig

__all__ = ["VARIANTS", "variant_config"]

VARIANTS: dict[str, dict[str, Any]] = {
    "base": {"augment": None, "bg_scale": None},
    "base_DA": {"bg_scale": None},
    "BG192": {"bg_scale": 3.0},
    "BG256": {"bg_scale": 4.0},
    "BG320": {"bg_scale": 5.0},
}


def variant_config(name: str, **overrides: Any) -> TrainConfig:
    """The :class:`~offroadlib.config.TrainConfig` of variant ``name`` with ``overrides`` applied on top
    (the variants with augmentation use the default :class:`~offroadlib.config.AugmentConfig`).

    Raises:
        OffroadError: unknown variant or config key.

    Examples:
        >>> variant_config("BG192", steps=1).bg_scale, variant_config("base").in_channels
        (3.0, 3)
    """
    if name not in VARIANTS:
        raise OffroadError(f"unknown variant '{name}' (choose from {', '.join(VARIANTS)})")
    return TrainConfig.from_dict({**VARIANTS[name], **overrides})
