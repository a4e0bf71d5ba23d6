"""User-facing errors.

Every error a user can cause with bad input (a manifest, an annotation file, a CLI argument) is an
:class:`OffroadError`. The CLI prints its message on one line, without a traceback, and exits 1.
Messages name the file, the record (frame, anchor, ...) and the field, e.g.::

    data/A/manifest.yaml: frame '000012', field 'anchors[3].box': box (630, 10, 32, 32) leaves the 640x360 image
"""
from __future__ import annotations

from pathlib import Path


class OffroadError(ValueError):
    """Bad input from the user. ``str(err)`` is a complete, one-line explanation."""


def where(path: str | Path | None = None, record: str | None = None, field: str | None = None) -> str:
    """Format the location prefix ``file: record, field 'x':`` used by every error message."""
    parts = []
    if path is not None:
        parts.append(str(path))
    loc = []
    if record is not None:
        loc.append(record)
    if field is not None:
        loc.append(f"field '{field}'")
    if loc:
        parts.append(", ".join(loc))
    return ": ".join(parts)


def fail(message: str, path: str | Path | None = None, record: str | None = None,
         field: str | None = None) -> "OffroadError":
    """Build an :class:`OffroadError` with the standard location prefix (raise the result)."""
    prefix = where(path, record, field)
    return OffroadError(f"{prefix}: {message}" if prefix else message)
