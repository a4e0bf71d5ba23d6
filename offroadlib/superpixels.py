"""Superpixels of an image (scikit-image SLIC or Felzenszwalb), one implementation for every stage.

Used by the superpixel refinement of segmentations (:mod:`offroadlib.inference.refine`, which re-exports it) and
by the whole-frame network's anchor regions (:func:`offroadlib.method.frame_train.anchor_regions`), so both see
the same regions.
"""
from __future__ import annotations

import numpy as np

from .checks import check_shape
from .errors import OffroadError

__all__ = ["METHODS", "superpixels"]

METHODS = ("slic", "felzenszwalb")


def superpixels(image: np.ndarray, method: str = "slic", n_segments: int = 600, compactness: float = 10.0,
                scale: float = 100.0, seed: int = 0) -> np.ndarray:
    """Superpixel ids ``(H, W)`` int64 (0..S-1) of an ``(H, W, 3)`` uint8 image.

    Args:
        method: ``"slic"`` (``n_segments``, ``compactness``) or ``"felzenszwalb"`` (``scale``).
        n_segments: SLIC's target count, scaled by the caller to the image size if wanted.
    Raises:
        OffroadError: unknown method or a bad image shape.
    """
    from skimage.segmentation import felzenszwalb, slic

    check_shape(image, ("H", "W", 3), "image")
    if method == "slic":
        sp = slic(image, n_segments=int(n_segments), compactness=float(compactness), start_label=0)
    elif method == "felzenszwalb":
        sp = felzenszwalb(image, scale=float(scale), sigma=0.8, min_size=20)
    else:
        raise OffroadError(f"superpixel method must be one of {METHODS}, got {method!r}")
    return np.asarray(sp, np.int64)
