"""What every config dataclass shares: ``to_dict`` / ``from_dict`` / ``defaults`` (:class:`_Config`) and the coercion
of CLI / YAML / JSON values by the fields' annotations (:func:`_coerce`); the classes are :mod:`offroadlib.config`'s."""
from __future__ import annotations

import typing
from dataclasses import MISSING, asdict, fields
from typing import Any

from .checks import check_config_keys
from .errors import OffroadError


def _coerce(cls: type, d: Any, what: str) -> dict[str, Any]:
    """Check ``d``'s keys against dataclass ``cls`` and coerce CLI / YAML scalars by the fields'
    annotations (3 -> 3.0 for floats, "3" -> 3 for ints, a mapping -> a nested config)."""
    if not isinstance(d, dict):
        raise OffroadError(f"{what} config must be a mapping, got {type(d).__name__}")
    check_config_keys(cls, d, what)
    hints = typing.get_type_hints(cls)
    out = {}
    for k, v in d.items():
        t = hints[k]
        args = typing.get_args(t)
        optional = typing.get_origin(t) is typing.Union and type(None) in args
        if optional:
            t = next(a for a in args if a is not type(None))
        if v is None and optional:
            out[k] = None
            continue
        if isinstance(t, type) and issubclass(t, _Config):  # a nested config: a mapping of its fields
            if not isinstance(v, (dict, t)):
                raise OffroadError(f"{what} config {k}: expected a mapping of {t.__name__} fields"
                                   f"{' or null' if optional else ''}, got {v!r}")
            out[k] = v if isinstance(v, t) else t.from_dict(v)
            continue
        if typing.get_origin(t) is tuple:  # a list of numbers (YAML / JSON) -> a tuple of floats
            if not isinstance(v, (list, tuple)) or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
                raise OffroadError(f"{what} config {k}: expected a list of numbers, got {v!r}")
            out[k] = tuple(float(x) for x in v)
            continue
        try:
            if t is bool:
                if not isinstance(v, bool):
                    raise ValueError
            elif t in (int, float):
                if isinstance(v, bool) or v is None:
                    raise ValueError
                if t is int and isinstance(v, float) and not v.is_integer():
                    raise ValueError
                v = t(v)
            elif t is str and not isinstance(v, str):
                raise ValueError
        except (TypeError, ValueError, OverflowError):
            name = t.__name__ if isinstance(t, type) else str(t)
            raise OffroadError(f"{what} config {k}: expected {name}, got {v!r}") from None
        out[k] = v
    return out


class _Config:
    """``to_dict`` / ``from_dict`` shared by the config dataclasses (``_what`` names them in errors)."""

    _what = "config"

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        """Build from a (possibly partial) mapping; unknown keys and wrong types raise
        :class:`OffroadError` naming them; missing keys take their defaults."""
        return cls(**_coerce(cls, d, cls._what))

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Field name -> default value."""
        out = {}
        for f in fields(cls):
            out[f.name] = f.default_factory() if f.default is MISSING else f.default
        return out
