"""The one ``--set key=value`` parser (``train``, ``study`` and every command that takes overrides).

A value is read as a YAML scalar or flow collection (``steps=20`` -> 20, ``lr=1e-3`` -> 0.001,
``bg_scale=null`` -> None, ``x=[1, 2]`` -> a list; an empty value is None, as in YAML); a dotted key
names a nested field (``augment.hue=0.1`` -> ``{"augment": {"hue": 0.1}}``).
"""
from __future__ import annotations

from typing import Any, Iterable

import yaml

from .errors import fail

__all__ = ["parse_value", "parse_set", "parse_sets"]


def parse_value(raw: str) -> Any:
    """A ``--set`` value as YAML reads it, with YAML 1.1's gap filled (``1e-3`` is a float, not a string).

    Examples:
        >>> parse_value("20"), parse_value("1e-3"), parse_value("null"), parse_value(""), parse_value("[1, 2]")
        (20, 0.001, None, None, [1, 2])
        >>> parse_value("yes please")
        'yes please'
    """
    if not raw.strip():
        return None
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        return raw
    if isinstance(value, str) and value.strip().lower() not in ("nan", "inf", "-inf", "+inf"):
        try:
            return float(value)
        except ValueError:
            pass
    return value


def parse_set(item: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, value)``.

    Raises:
        OffroadError: no ``=`` or an empty key (the message quotes the item).
    """
    if "=" not in item or not item.split("=", 1)[0].strip():
        raise fail(f"--set '{item}': expected key=value")
    key, raw = item.split("=", 1)
    return key.strip(), parse_value(raw)


def parse_sets(items: Iterable[str]) -> dict[str, Any]:
    """``["a=1", "b.c=null"]`` -> ``{"a": 1, "b": {"c": None}}`` (later items win).

    Examples:
        >>> parse_sets(["steps=3", "augment.hue=0.1", "augment.grey=0"])
        {'steps': 3, 'augment': {'hue': 0.1, 'grey': 0}}
    """
    out: dict[str, Any] = {}
    for item in items:
        key, value = parse_set(item)
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                node[p] = {}
            node = node[p]
        node[parts[-1]] = value
    return out
