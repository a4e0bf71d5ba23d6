"""Exact sliding-window segmentation (the paper's online step); label colours are :mod:`offroadlib.colors`.

The region of interest (ROI; the paper uses the bottom half) is tiled by ``stride x stride``
blocks. One window per block, centred on the block (pixel centre convention of
``docs/CONVENTIONS.md``: pixel column i has u = i), of the foreground size, is encoded and takes
the label of the most similar centre (argmax cosine, :func:`offroadlib.method.cluster.assign`); that
label fills the block. So every ROI pixel gets the label of the window centred (up to stride/2)
on it: this is the exact, expensive method (the paper: ~30 ms per patch on a TITAN X).

Border blocks: a window must lie inside the ROI. With ``border="clamp"`` (default, as the
authors' code shifts border patches inward) the window of a border block is shifted inward until
it fits, so the whole ROI is labelled; windows shared by several border blocks are encoded once.
With ``border="drop"`` those blocks stay unlabelled (-1). An ROI smaller than one window gives a
map of -1 with a warning.

Outside the labelled region: ``labels = -1``, ``similarity = margin = 0`` and ``valid = False``
(mapping code must use ``valid``, never test the floats).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from ..checks import check_shape
from ..method.cluster import assign
from ..method.embed import EmbedFn
from ..errors import fail

__all__ = ["EmbedFn", "BlockGrid", "Segmentation", "resolve_roi", "window_centers", "segment_exact",
           "label_agreement"]


Roi = Union[str, tuple[int, int, int, int]]


def resolve_roi(height: int, width: int, roi: Roi = "bottom_half") -> tuple[int, int, int, int]:
    """ROI as integer pixel bounds ``(x0, y0, x1, y1)`` (x1, y1 exclusive), clipped to the image.

    ``roi``: ``"bottom_half"`` (rows ``H // 2 .. H``), ``"full"``, or a tuple ``(x0, y0, x1, y1)``.

    Examples:
        >>> resolve_roi(360, 640)
        (0, 180, 640, 360)
    """
    if isinstance(roi, str):
        if roi == "bottom_half":
            return (0, height // 2, width, height)
        if roi == "full":
            return (0, 0, width, height)
        raise fail(f"unknown roi '{roi}' (use 'bottom_half', 'full' or (x0, y0, x1, y1))")
    try:
        x0, y0, x1, y1 = (int(v) for v in roi)
    except (TypeError, ValueError):
        raise fail(f"roi must be 'bottom_half', 'full' or (x0, y0, x1, y1), got {roi!r}") from None
    x0, x1 = max(0, x0), min(width, x1)
    y0, y1 = max(0, y0), min(height, y1)
    if x1 <= x0 or y1 <= y0:
        raise fail(f"roi {tuple(roi)} is empty inside the {width}x{height} image")
    return (x0, y0, x1, y1)


def _axis(lo: int, hi: int, stride: int, fg_size: int, border: str):
    """Blocks along one axis: unique window centres ``(n,)`` and, per block, its window index (-1 = none)."""
    starts = np.arange(lo, hi, stride)
    centre = (starts + np.minimum(starts + stride, hi) - 1) / 2.0
    cmin, cmax = lo - 0.5 + fg_size / 2.0, hi - 0.5 - fg_size / 2.0
    if cmax < cmin:  # ROI narrower than a window
        return np.zeros(0), np.full(len(starts), -1, np.int64)
    if border == "clamp":
        centre = np.clip(centre, cmin, cmax)
        uniq, idx = np.unique(centre, return_inverse=True)
        return uniq, idx.astype(np.int64)
    ok = (centre >= cmin) & (centre <= cmax)
    idx = np.where(ok, np.cumsum(ok) - 1, -1).astype(np.int64)
    return centre[ok], idx


@dataclass
class BlockGrid:
    """How windows map to pixels. ``xs (gw,)``, ``ys (gh,)``: unique window centres per axis;
    ``col_of_block (nbx,)``, ``row_of_block (nby,)``: window index of each block (-1 = none)."""

    roi: tuple[int, int, int, int]
    stride: int
    fg_size: int  # the window side
    xs: np.ndarray
    ys: np.ndarray
    col_of_block: np.ndarray
    row_of_block: np.ndarray
    shape: tuple[int, int]  # image (H, W)
    _pixel_windows: Optional[np.ndarray] = field(default=None, repr=False, compare=False)

    @property
    def n_windows(self) -> int:
        return int(len(self.xs) * len(self.ys))

    def pixel_windows(self) -> np.ndarray:
        """``(y1 - y0, x1 - x0)`` int64: the window index (row-major over ``(gh, gw)``) of every ROI pixel,
        -1 where its block has none. Computed once per grid."""
        if self._pixel_windows is None:
            x0, y0, x1, y1 = self.roi
            r = self.row_of_block[(np.arange(y0, y1) - y0) // self.stride]  # window row of every ROI row
            c = self.col_of_block[(np.arange(x0, x1) - x0) // self.stride]
            ok = (r[:, None] >= 0) & (c[None, :] >= 0)
            self._pixel_windows = np.where(ok, r[:, None] * len(self.xs) + c[None, :], -1).astype(np.int64)
        return self._pixel_windows

    def fill(self, values: np.ndarray, fill_value=0) -> np.ndarray:
        """Spread per-window ``values (M,)`` (row-major over ``(gh, gw)``) to an ``(H, W)`` map."""
        h, w = self.shape
        values = np.asarray(values)
        out = np.full((h, w), fill_value, dtype=values.dtype)
        if values.size == 0:
            return out
        x0, y0, x1, y1 = self.roi
        ext = np.append(values.ravel(), np.asarray(fill_value, values.dtype))  # index -1 -> fill_value
        out[y0:y1, x0:x1] = ext[self.pixel_windows()]
        return out


def window_centers(height: int, width: int, roi: Roi = "bottom_half", stride: int = 3,
                   fg_size: int = 32, border: str = "clamp") -> tuple[np.ndarray, BlockGrid]:
    """Centres of the sliding windows over the ROI.

    Args:
        height, width: image size.
        roi: see :func:`resolve_roi`.
        stride: block size in pixels (the paper: 3).
        fg_size: side of the (foreground) window in pixels (it must fit inside the ROI).
        border: ``"clamp"`` (shift border windows inward) or ``"drop"`` (leave those blocks -1).

    Returns:
        ``centers (M, 2)`` float32 ``[x, y]`` (row-major: y slow, x fast) and the :class:`BlockGrid`.

    Examples:
        >>> c, g = window_centers(12, 12, roi="full", stride=3, fg_size=10)
        >>> c[:2, 0].tolist(), g.n_windows, g.col_of_block.tolist()
        ([4.5, 6.5], 4, [0, 0, 1, 1])
    """
    if int(stride) < 1 or int(fg_size) < 1:
        raise fail(f"stride and window side fg_size must be >= 1, got stride={stride}, fg_size={fg_size}")
    if border not in ("clamp", "drop"):
        raise fail(f"border must be 'clamp' or 'drop', got '{border}'")
    r = resolve_roi(int(height), int(width), roi)
    xs, col = _axis(r[0], r[2], int(stride), int(fg_size), border)
    ys, row = _axis(r[1], r[3], int(stride), int(fg_size), border)
    gx, gy = np.meshgrid(xs, ys)
    centers = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32).reshape(-1, 2)
    grid = BlockGrid(r, int(stride), int(fg_size), xs, ys, col, row, (int(height), int(width)))
    return centers, grid


@dataclass
class Segmentation:
    """Output of :func:`segment_exact`. Maps are ``(H, W)``; outside ``valid``: labels -1, floats 0."""

    labels: np.ndarray       # (H, W) int64, -1 = not segmented
    similarity: np.ndarray   # (H, W) float32 cosine to the best centre
    margin: np.ndarray       # (H, W) float32 best minus second-best cosine
    valid: np.ndarray        # (H, W) bool
    roi: tuple[int, int, int, int]
    stride: int
    n_windows: int
    seconds: float


def segment_exact(embed_fn: EmbedFn, image: np.ndarray, centres: np.ndarray, roi: Roi = "bottom_half",
                  stride: int = 3, batch: int = 2048, fg_size: int | None = None,
                  border: str = "clamp") -> Segmentation:
    """Segment one image by encoding one window per ``stride x stride`` block of the ROI.

    Args:
        embed_fn: :data:`EmbedFn`; called once per batch of at most ``batch`` windows.
        image: ``(H, W, 3)`` uint8.
        centres: ``(K, D)`` cluster centres.
        roi, stride, border: see :func:`window_centers`.
        fg_size: window side; default ``embed_fn.fg_size`` when it has one, else 32.

    Returns:
        :class:`Segmentation`.

    Examples:
        >>> img = np.zeros((40, 40, 3), np.uint8); img[:, :20, 0] = 255  # red | black
        >>> mean_rgb = lambda im, c: im[c[:, 1].astype(int), c[:, 0].astype(int)].astype(np.float32) + 1
        >>> s = segment_exact(mean_rgb, img, np.array([[1., 1, 1], [1, 0, 0]]), roi="full", fg_size=4)
        >>> s.labels[0, [0, 39]].tolist(), bool(s.valid.all())
        ([1, 0], True)
    """
    t0 = time.perf_counter()
    image = np.asarray(image)
    check_shape(image, ("H", "W", 3), "image")
    centres = np.asarray(centres, dtype=np.float32)
    check_shape(centres, ("K", "D"), "centres")
    if fg_size is None:
        fg_size = int(getattr(embed_fn, "fg_size", 32))
    h, w = image.shape[:2]
    centers, grid = window_centers(h, w, roi, stride, fg_size, border)
    m = len(centers)
    if m == 0:
        warnings.warn(f"no window of {fg_size} px fits the ROI {grid.roi} of a {w}x{h} image: "
                      "nothing segmented", RuntimeWarning, stacklevel=2)
    lab = np.empty(m, np.int64)
    sim = np.empty(m, np.float32)
    mar = np.empty(m, np.float32)
    for s in range(0, m, max(1, int(batch))):  # one iteration per batch of windows
        z = np.asarray(embed_fn(image, centers[s:s + batch]), dtype=np.float32)
        check_shape(z, (len(centers[s:s + batch]), centres.shape[1]), "embed_fn output")
        lab[s:s + batch], sim[s:s + batch], mar[s:s + batch] = assign(z, centres)
    valid = grid.fill(np.ones(m, bool), False)
    return Segmentation(labels=grid.fill(lab, -1), similarity=grid.fill(sim, 0.0), margin=grid.fill(mar, 0.0),
                        valid=valid, roi=grid.roi, stride=grid.stride, n_windows=m,
                        seconds=time.perf_counter() - t0)


def label_agreement(a: Sequence[Segmentation], b: Sequence[Segmentation]) -> float:
    """Share of pixels, pooled over frames, where two segmentations of the same frames give the same
    label (pixels valid in both); NaN when no pixel is.

    Examples:
        >>> one = lambda lab: Segmentation(np.array(lab), np.zeros(2), np.zeros(2), np.ones(2, bool), (0, 0, 2, 1), 1, 2, 0.0)
        >>> label_agreement([one([0, 1]), one([2, 2])], [one([0, 0]), one([2, 2])])
        0.75
    """
    num = den = 0
    for x, y in zip(a, b):
        both = x.valid & y.valid
        num += int((x.labels[both] == y.labels[both]).sum())
        den += int(both.sum())
    return num / den if den else float("nan")
