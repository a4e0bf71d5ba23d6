"""Regions drawn in an annotation tool (polygons and masks) -> anchor boxes placed inside them.

A polygon marks one terrain region (LabelMe ``polygon``, COCO ``segmentation``, CVAT ``<polygon>``); so does
a mask (LabelMe ``mask``, COCO run-length ``segmentation``, CVAT ``<mask>``: what brush and SAM-style tools
draw), held as :class:`MaskRegion`, a bit mask and the image position of its top-left pixel.
The regions of one image are rasterised in drawing order (a later polygon covers an earlier one,
as the tools display them), clipped to the image; inside each region the simulated annotator's
purity rule places the boxes (:func:`offroadlib.data.annotate.simulate_anchors`): a box lies where at
least ``purity`` of it is this region, boxes of one region overlap little, and the bottom half is
preferred. A region too small
or too thin for one box gives none (reported by the caller, never an error for the whole file).

Examples:
    >>> import numpy as np
    >>> sq = np.array([[0, 0], [40, 0], [40, 30], [0, 30]], float)
    >>> boxes = polygon_boxes([sq], (64, 48), box_size=8, per_polygon=3, seed=0)
    >>> len(boxes[0]), bool(all(b[0] + b[2] <= 41 and b[1] + b[3] <= 31 for b in boxes[0]))
    (3, True)
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np


__all__ = ["MaskRegion", "rasterize_polygons", "polygon_boxes", "clip_polygon_share",
           "region_share_outside", "rotate_about", "ellipse_polygon", "runs_to_mask"]


@dataclass(frozen=True)
class MaskRegion:
    """A drawn mask: ``mask (h, w)`` bool whose pixel (0, 0) is image pixel ``(x0, y0)`` (may lie outside)."""

    x0: int
    y0: int
    mask: np.ndarray


Region = Union[np.ndarray, MaskRegion]


def _rotate(d: np.ndarray, degrees: float) -> np.ndarray:
    a = np.deg2rad(degrees)
    return np.c_[d[:, 0] * np.cos(a) - d[:, 1] * np.sin(a), d[:, 0] * np.sin(a) + d[:, 1] * np.cos(a)]


def rotate_about(x0: float, y0: float, pts: np.ndarray, degrees: float) -> np.ndarray:
    """``pts (n, 2)`` rotated by ``degrees`` about ``(x0, y0)``, clockwise on screen (image y points down), as
    CVAT and Label Studio rotate shapes."""
    return np.array([x0, y0]) + _rotate(np.asarray(pts, np.float64) - [x0, y0], degrees)


def ellipse_polygon(cx: float, cy: float, rx: float, ry: float, degrees: float = 0.0, n: int = 32) -> np.ndarray:
    """An ellipse (centre, radii, rotation as :func:`rotate_about`) as an ``(n, 2)`` polygon: the LabelMe circle,
    the CVAT and the Label Studio ellipse.

    Examples:
        >>> ellipse_polygon(10, 5, 2, 1, n=4).round(6).tolist()
        [[12.0, 5.0], [10.0, 6.0], [8.0, 5.0], [10.0, 4.0]]
    """
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.array([cx, cy]) + _rotate(np.c_[rx * np.cos(t), ry * np.sin(t)], degrees)


def runs_to_mask(counts: np.ndarray, h: int, w: int, column_major: bool = False) -> np.ndarray:
    """``(h, w)`` bool of run lengths that alternate unset and set pixels, unset first, row by row (CVAT's masks)
    or ``column_major`` (COCO's). The runs must sum to ``h * w`` (checked by the callers, who name the field)."""
    bits = np.repeat(np.arange(len(counts)) % 2 == 1, counts)
    return bits.reshape(w, h).T if column_major else bits.reshape(h, w)


def _paint(out: np.ndarray, reg: MaskRegion, value: int) -> int:
    """Set ``out`` to ``value`` where ``reg`` is set inside the image; returns how many of its pixels are inside."""
    h, w = out.shape
    mh, mw = reg.mask.shape
    ys, xs = max(reg.y0, 0), max(reg.x0, 0)
    ye, xe = min(reg.y0 + mh, h), min(reg.x0 + mw, w)
    if ye <= ys or xe <= xs:
        return 0
    part = reg.mask[ys - reg.y0:ye - reg.y0, xs - reg.x0:xe - reg.x0]
    out[ys:ye, xs:xe][part] = value
    return int(part.sum())


def rasterize_polygons(polygons: Sequence[Region], size: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` int32 region index (0-based, drawing order; -1 = no region) of polygons ``(n_i, 2)`` [x, y]
    and :class:`MaskRegion` s.

    Pixel (i, j) belongs to a polygon when its centre (u, v) = (i, j) lies inside (scikit-image's
    scan-line fill), parts outside the ``size = (W, H)`` image are cut off.
    """
    from skimage.draw import polygon as fill

    w, h = size
    out = np.full((h, w), -1, np.int32)
    for k, p in enumerate(polygons):  # one fill per region (a handful per image)
        if isinstance(p, MaskRegion):
            _paint(out, p, k)
            continue
        p = np.asarray(p, np.float64)
        rr, cc = fill(p[:, 1], p[:, 0], shape=(h, w))
        out[rr, cc] = k
    return out


def region_share_outside(region: Region, size: tuple[int, int]) -> float:
    """Share of a polygon's area or a mask's pixels that lies outside the ``(W, H)`` image (0 = fully inside)."""
    if isinstance(region, MaskRegion):
        inside = _paint(np.zeros((size[1], size[0]), np.int8), region, 1)
        return float(1.0 - inside / max(int(region.mask.sum()), 1))
    return clip_polygon_share(region, size)


def clip_polygon_share(polygon: np.ndarray, size: tuple[int, int]) -> float:
    """Share of the polygon's area (shoelace) that lies outside the ``(W, H)`` image (0 = fully inside)."""
    from skimage.draw import polygon as fill

    p = np.asarray(polygon, np.float64)
    area = 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], 1)) - np.dot(p[:, 1], np.roll(p[:, 0], 1)))
    if area <= 0:
        return 0.0
    rr, _ = fill(p[:, 1], p[:, 0], shape=(size[1], size[0]))
    return float(max(0.0, 1.0 - len(rr) / area))


def polygon_boxes(polygons: Sequence[Region], size: tuple[int, int], box_size: int, per_polygon: int = 4,
                  purity: float = 0.9, seed: int = 0, key: str = "") -> list[np.ndarray]:
    """Boxes ``(n_k, 4)`` float32 ``[x, y, w, h]`` inside each polygon of one image (``n_k <= per_polygon``).

    Args:
        polygons: ``(n_i, 2)`` vertex arrays ``[x, y]`` in pixels, or :class:`MaskRegion` s, in drawing order.
        size: image ``(W, H)``.
        box_size: box side (px).
        per_polygon: boxes wanted per polygon.
        purity: minimum share of the box inside its polygon.
        seed, key: the draw is seeded by ``(seed, crc32(key), polygon index)`` (same file, same boxes).
    """
    from ..annotate import simulate_anchors

    region = rasterize_polygons(polygons, size)
    out = []
    for k in range(len(polygons)):  # one annotator call per polygon
        mask = (region == k).astype(np.int32)  # 1 this region, 0 anything else (ignored)
        if not mask.any():
            out.append(np.zeros((0, 4), np.float32))
            continue
        rng = np.random.default_rng([int(seed), zlib.crc32(key.encode()), k])
        # the one class is this region: a box is >= purity inside it, the rest (<= 1 - purity) anything else
        boxes, _ = simulate_anchors(mask, n=int(per_polygon), box_size=int(box_size), purity=purity, rng=rng,
                                    ignore_ids=(0,), min_per_class=int(per_polygon), max_ignored=1.0 - purity)
        out.append(boxes.astype(np.float32).reshape(-1, 4))
    return out
