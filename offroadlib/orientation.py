"""EXIF orientation: photos stored sideways with a tag that says how to turn them upright.

Phones and many cameras write a JPEG's pixels as the sensor read them and an EXIF ``Orientation`` tag
(values 1-8) for the viewer. Image viewers, LabelMe and CVAT show (and annotate) the turned image, so
offroadlib reads it turned as well: :func:`offroadlib.io.read_image` returns the upright pixels and
:func:`offroadlib.data.adapters._common.image_size` the upright size, and an anchor drawn in the tool lands
where it was drawn. Every format but PNG is turned (JPEG, TIFF, WebP, ...); a PNG is read as stored, because
``segment``'s fast PNG decoder (kornia-rs) does not read the tag and both readers must agree.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

__all__ = ["ORIENTATION_TAG", "exif_orientation", "upright", "upright_size", "read_upright"]

ORIENTATION_TAG = 0x0112
_TURNED = (5, 6, 7, 8)  # the orientations that swap width and height


def exif_orientation(im) -> int:
    """The EXIF orientation (1-8) of an open Pillow image; 1 for a PNG, no tag or a tag out of range.

    Examples:
        >>> from PIL import Image
        >>> exif_orientation(Image.new("RGB", (4, 2)))
        1
    """
    if im.format == "PNG":
        return 1
    try:
        v = int(im.getexif().get(ORIENTATION_TAG, 1))
    except Exception:  # noqa: BLE001 - a malformed EXIF block is read as no tag, as viewers do
        return 1
    return v if 1 <= v <= 8 else 1


def upright(im):
    """An open Pillow image turned upright by ``ImageOps.exif_transpose`` (``im`` itself when it is upright)."""
    from PIL import ImageOps

    return ImageOps.exif_transpose(im) if exif_orientation(im) != 1 else im


def upright_size(im) -> tuple[int, int]:
    """``(W, H)`` of an open Pillow image once turned upright (width and height swap for 5-8)."""
    w, h = int(im.size[0]), int(im.size[1])
    return (h, w) if exif_orientation(im) in _TURNED else (w, h)


def read_upright(path: str | Path) -> Optional[np.ndarray]:
    """The pixels of ``path`` turned upright by Pillow's ``ImageOps.exif_transpose`` when its orientation is not
    1, as an array of the image's own mode (``(H, W)`` or ``(H, W, C)``); None when it is upright (or Pillow
    cannot open it: the caller's decoder then reads it, or says what is wrong)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return None if exif_orientation(im) == 1 else np.asarray(upright(im))
    except Exception:  # noqa: BLE001 - unreadable here: read_image's decoder gives the clean error
        return None
