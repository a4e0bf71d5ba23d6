"""Argument checks at the door of public functions (one helper, used everywhere)."""
from __future__ import annotations

from typing import Any, Sequence

from .errors import OffroadError

__all__ = ["check_shape", "check_config_keys", "check_view_scales"]


def check_shape(x: Any, shape: Sequence[int | str | None], name: str = "input") -> None:
    """Raise :class:`~offroadlib.errors.OffroadError` (a ``ValueError``) unless ``x.shape`` matches ``shape``.

    ``shape`` entries: an int (exact), ``None`` or a letter (any size), and a trailing ``"..."``
    for any further dimensions. The message says what was expected and what came.

    Examples:
        >>> import numpy as np
        >>> check_shape(np.zeros((5, 3)), ("N", 3), "points")
        >>> check_shape(np.zeros((5, 2)), ("N", 3), "points")
        Traceback (most recent call last):
        ...
        offroadlib.errors.OffroadError: points: expected shape (N, 3), got (5, 2)
    """
    got = tuple(getattr(x, "shape", ()))
    spec = list(shape)
    ellipsis = bool(spec) and spec[-1] == "..."
    if ellipsis:
        spec = spec[:-1]
    ok = len(got) >= len(spec) if ellipsis else len(got) == len(spec)
    if ok:
        for g, s in zip(got, spec):
            if isinstance(s, int) and g != s:
                ok = False
                break
    if not ok:
        want = "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise OffroadError(f"{name}: expected shape {want}, got {got}")


def check_config_keys(cls: type, d: Any, what: str) -> None:
    """Raise :class:`OffroadError` when the mapping ``d`` has keys that are not fields of dataclass ``cls``.

    Examples:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class C:
        ...     a: int = 1
        >>> check_config_keys(C, {"a": 2}, "demo")
        >>> check_config_keys(C, {"b": 2}, "demo")
        Traceback (most recent call last):
        ...
        offroadlib.errors.OffroadError: unknown demo config key(s) ['b'] (known: a)
    """
    from dataclasses import fields

    names = {f.name for f in fields(cls)}
    bad = sorted(set(d) - names)
    if bad:
        raise OffroadError(f"unknown {what} config key(s) {bad} (known: {', '.join(sorted(names))})")


def check_view_scales(value: Any, what: str) -> tuple[float, ...]:
    """``value`` as a tuple of clip scales (``EncoderConfig.view_scales``, the real recipe's), or one
    :class:`~offroadlib.errors.OffroadError` naming ``what`` and the field.

    Examples:
        >>> check_view_scales([1, 1.5], "recipe")
        (1.0, 1.5)
        >>> check_view_scales([0], "recipe")
        Traceback (most recent call last):
        ...
        offroadlib.errors.OffroadError: recipe view_scales must be a non-empty list of scales > 0, got [0]
    """
    try:
        scales = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        scales = ()
    if not scales or min(scales) <= 0:
        raise OffroadError(f"{what} view_scales must be a non-empty list of scales > 0, got {value!r}")
    return scales
