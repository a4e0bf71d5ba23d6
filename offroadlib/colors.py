"""Label colours: the one cluster palette and the one label-map colouring (figures, PNGs, PLY files).

:func:`cluster_palette` gives cluster ids fixed, distinct colours (tab10, then tab20's light shades,
then HSV); true classes use the manifest's palette (:meth:`offroadlib.data.manifest.Manifest.class_colors`).
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .checks import check_shape
from .errors import fail

__all__ = ["cluster_palette", "colorize"]


def cluster_palette(k: int) -> np.ndarray:
    """``(k, 3)`` uint8 distinct colours in a fixed order (tab10, then tab20's light shades, then HSV).

    Examples:
        >>> cluster_palette(3).tolist()
        [[31, 119, 180], [255, 127, 14], [44, 160, 44]]
    """
    from matplotlib import colormaps

    base = np.asarray(colormaps["tab10"].colors)
    light = np.asarray(colormaps["tab20"].colors)[1::2]
    cols = np.concatenate([base, light])
    if k > len(cols):
        hue = np.linspace(0, 1, k - len(cols), endpoint=False)
        cols = np.concatenate([cols, colormaps["hsv"](hue)[:, :3]])
    return np.round(cols[:k] * 255).astype(np.uint8)


def colorize(labels: np.ndarray, palette: Optional[np.ndarray] = None, invalid: Sequence[int] = (0, 0, 0),
             out_of_range: str = "raise") -> np.ndarray:
    """Colour a label map ``(H, W)`` int with ``palette (K, 3)`` -> ``(H, W, 3)`` uint8.

    Negative labels get ``invalid``; a label ``>= K`` raises (``out_of_range="raise"``) or gets
    ``invalid`` too (``"invalid"``: e.g. ignore ids of a ground-truth mask). ``palette=None``:
    :func:`cluster_palette` for the labels present.

    Examples:
        >>> colorize(np.array([[0, 1], [-1, 1]]), np.array([[255, 0, 0], [0, 255, 0]], np.uint8))[1, 0].tolist()
        [0, 0, 0]
    """
    labels = np.asarray(labels)
    if palette is None:
        palette = cluster_palette(max(int(labels.max()) + 1, 1) if labels.size else 1)
    palette = np.asarray(palette, dtype=np.uint8)
    check_shape(palette, ("K", 3), "palette")
    if out_of_range not in ("raise", "invalid"):
        raise fail(f"out_of_range must be 'raise' or 'invalid', got '{out_of_range}'")
    if out_of_range == "raise" and labels.size and labels.max() >= len(palette):
        raise fail(f"label {int(labels.max())} has no colour in a palette of {len(palette)}")
    lut = np.concatenate([np.asarray(invalid, np.uint8)[None], palette])
    return lut[np.where(labels < len(palette), np.clip(labels, -1, None), -1) + 1]
