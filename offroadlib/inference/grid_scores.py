"""Scoring a dense map on a regular grid of window centres: labels, cosine and margin per window.

:func:`assign_grid` gives the numbers of reading the map bilinearly at every centre
(:func:`~offroadlib.inference.dense_encoder.sample_map`, ``align_corners=False``, border padding) and
taking the argmax cosine to the centres, but in the map's own space (see its docstring); the fast
path (:func:`offroadlib.inference.dense.segment_fast`) calls it once per frame.
"""
from __future__ import annotations

import numpy as np
import torch

__all__ = ["assign_grid", "grid_cosines", "top2"]


def _taps(u: np.ndarray, n_in: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear taps of ``grid_sample`` (``align_corners=False``, ``padding_mode="border"``) along one axis:
    input-pixel positions ``u`` on a map of ``n`` cells over ``n_in`` pixels -> ``(i0, i1, weight of i1)``."""
    x = np.clip((np.asarray(u, np.float64) + 0.5) * n / n_in - 0.5, 0.0, n - 1)
    i0 = np.floor(x).astype(np.int64)
    return i0, np.minimum(i0 + 1, n - 1), x - i0


def assign_grid(fmap: torch.Tensor, us: np.ndarray, vs: np.ndarray, in_hw: tuple[int, int], centres: torch.Tensor):
    """See :func:`grid_cosines`: ``labels (M,)``, ``best cosine (M,)``, ``margin (M,)`` of the map's grid points."""
    dots, norm = grid_cosines(fmap, us, vs, in_hw, torch.nn.functional.normalize(centres.float(), dim=1))
    return top2(dots, norm)


def top2(dots: torch.Tensor, norm: torch.Tensor):
    """``dots (K, M)`` / ``norm (M,)`` -> ``labels (M,)``, ``best cosine (M,)``, ``margin (M,)`` (one centre: margin
    = cosine + 1)."""
    if dots.shape[0] >= 2:
        top = torch.topk(dots, 2, dim=0)
        return top.indices[0], top.values[0] / norm, (top.values[0] - top.values[1]) / norm
    return torch.zeros(dots.shape[1], dtype=torch.int64, device=dots.device), dots[0] / norm, dots[0] / norm + 1.0


def grid_cosines(fmap: torch.Tensor, us: np.ndarray, vs: np.ndarray, in_hw: tuple[int, int], centres: torch.Tensor):
    """Score every point of the grid ``vs x us`` (input pixels) of a map ``(D, h, w)`` against ``centres (K, D)``:
    the bilinearly read (unnormalised) embedding's dot products and its norm (:func:`assign_grid` takes the argmax
    cosine, with its cosine and margin).

    The same numbers as reading the map with :func:`~offroadlib.inference.dense_encoder.sample_map` and
    scoring every column (to float rounding; ``tests/test_dense.py`` compares them), computed in the map's own
    space, never at the grid's ``D``-dim resolution: the dot products with the centres are linear, so they are
    taken on the map (``K`` channels) and interpolated; the squared norm of a bilinear mix of four cells is a
    quadratic form in their dot products, so five ``(h, w)`` Gram maps (each cell with itself, its right, lower,
    lower-right neighbour, and the right neighbour with the lower one) give it at every grid point. Cost:
    ``(K + 5) D h w`` multiply-adds plus a few per grid point. Returns the dot products ``(K, M)`` with the
    ``centres`` as given (:func:`assign_grid` normalises them first) and the norms ``(M,)`` of the read embeddings,
    row-major over ``(len(vs), len(us))``.
    """
    d, h, w = fmap.shape
    dev = fmap.device
    z = fmap.float()
    c = centres.float()
    k = c.shape[0]
    x0, x1, ax = (torch.from_numpy(v).to(dev) for v in _taps(us, in_hw[1], w))
    y0, y1, ay = (torch.from_numpy(v).to(dev) for v in _taps(vs, in_hw[0], h))
    ax, ay = ax.float()[None, :], ay.float()[:, None]                      # (1, gw), (gh, 1)
    p = (c @ z.reshape(d, h * w)).reshape(k, h, w)                          # (K, h, w) dot products
    px = p.index_select(2, x0) * (1 - ax) + p.index_select(2, x1) * ax      # (K, h, gw): along x
    dots = (px.index_select(1, y0) * (1 - ay) + px.index_select(1, y1) * ay).reshape(k, -1)  # (K, gh * gw)
    gram = torch.zeros(5, h, w, device=dev)                                 # 0 where a neighbour is missing
    gram[0] = torch.linalg.vecdot(z, z, dim=0)
    gram[1, :, :-1] = torch.linalg.vecdot(z[:, :, :-1], z[:, :, 1:], dim=0)  # right neighbour
    gram[2, :-1] = torch.linalg.vecdot(z[:, :-1], z[:, 1:], dim=0)           # lower
    gram[3, :-1, :-1] = torch.linalg.vecdot(z[:, :-1, :-1], z[:, 1:, 1:], dim=0)  # lower right
    gram[4, :-1, :-1] = torch.linalg.vecdot(z[:, :-1, 1:], z[:, 1:, :-1], dim=0)  # right with lower
    g0, g1 = (gram.double().index_select(2, x) for x in (x0, x1))          # (5, h, gw) at each x tap
    wx0, wx1, wy0, wy1 = 1 - ax.double(), ax.double(), 1 - ay.double(), ay.double()  # 0 where a tap repeats
    row = wx0 ** 2 * g0[0] + wx1 ** 2 * g1[0] + 2 * wx0 * wx1 * g0[1]      # (h, gw): |z|^2 within a map row
    cross = wx0 ** 2 * g0[2] + wx1 ** 2 * g1[2] + wx0 * wx1 * (g0[3] + g0[4])  # (h, gw): row r with row r + 1
    sq = wy0 ** 2 * row[y0] + wy1 ** 2 * row[y1] + 2 * wy0 * wy1 * cross[y0]  # (gh, gw)
    return dots, sq.clamp_min(1e-24).sqrt().float().reshape(-1)
