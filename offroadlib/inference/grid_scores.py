"""Scoring a dense map on a regular grid of window centres: labels, cosine and margin per window.

:func:`assign_grid` gives the numbers of reading the map bilinearly at every centre
(:func:`~offroadlib.inference.dense_encoder.sample_map`, ``align_corners=False``, border padding) and
taking the argmax cosine to the centres, but in the map's own space (see its docstring); the fast
path (:func:`offroadlib.inference.dense.segment_fast`) calls it once per frame.
"""
from __future__ import annotations

import numpy as np
import torch

__all__ = ["assign_grid"]


def _taps(u: np.ndarray, n_in: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear taps of ``grid_sample`` (``align_corners=False``, ``padding_mode="border"``) along one axis:
    input-pixel positions ``u`` on a map of ``n`` cells over ``n_in`` pixels -> ``(i0, i1, weight of i1)``."""
    x = np.clip((np.asarray(u, np.float64) + 0.5) * n / n_in - 0.5, 0.0, n - 1)
    i0 = np.floor(x).astype(np.int64)
    return i0, np.minimum(i0 + 1, n - 1), x - i0


def _tap_matrix(i0: np.ndarray, i1: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    """The taps as an interpolation matrix ``(len(i0), n)`` float32 (a row's two weights sum to 1)."""
    wts = np.zeros((len(i0), n), np.float64)
    np.add.at(wts, (np.arange(len(i0)), i0), 1 - a)
    np.add.at(wts, (np.arange(len(i0)), i1), a)
    return wts.astype(np.float32)


def assign_grid(fmap: torch.Tensor, us: np.ndarray, vs: np.ndarray, in_hw: tuple[int, int], centres: torch.Tensor):
    """Label every point of the grid ``vs x us`` (input pixels) of a map ``(D, h, w)``: the argmax cosine of the
    bilinearly read (unnormalised) embedding to the centres ``(K, D)``, with its cosine and margin.

    The same numbers as reading the map with :func:`~offroadlib.inference.dense_encoder.sample_map` and
    scoring every column (to float rounding; ``tests/test_dense.py`` compares them), computed cheaper: the map
    is interpolated along x by one matrix product, the dot products with the centres are linear so they are
    taken before the y interpolation (``K`` channels, not ``D``, with the same y taps as the norm), and the squared norm of a y-interpolated
    vector is ``(1-a)^2 |z0|^2 + a^2 |z1|^2 + 2a(1-a) z0.z1``. Returns ``labels (M,)``, ``best cosine (M,)``,
    ``margin (M,)``, row-major over ``(len(vs), len(us))``.
    """
    d, h, w = fmap.shape
    dev = fmap.device
    c = torch.nn.functional.normalize(centres.float(), dim=1)
    wx = torch.from_numpy(_tap_matrix(*_taps(us, in_hw[1], w), w).T.copy()).to(dev)  # (w, gw)
    zx = (fmap.float().reshape(d * h, w) @ wx).reshape(d, h, -1)          # (D, h, gw): interpolated along x
    y0, y1, ay = _taps(vs, in_hw[0], h)
    t0, t1 = torch.from_numpy(y0).to(dev), torch.from_numpy(y1).to(dev)
    a = torch.from_numpy(ay.astype(np.float32)).to(dev)[:, None]           # (gh, 1)
    p = torch.einsum("kd,dhw->khw", c, zx)                                 # (K, h, gw) dot products
    dots = p[:, t0] * (1 - a) + p[:, t1] * a                               # (K, gh, gw): interpolated along y
    sq = (zx * zx).sum(0)                                                  # (h, gw): |z|^2 of each row
    cross = (zx[:, :-1] * zx[:, 1:]).sum(0) if h > 1 else sq               # (h - 1, gw): z_i . z_(i+1)
    cr = torch.where((t1 > t0)[:, None], cross[torch.clamp(t0, max=max(h - 2, 0))], sq[t0])
    norm = ((1 - a) ** 2 * sq[t0] + a ** 2 * sq[t1] + 2 * a * (1 - a) * cr).clamp_min(1e-24).sqrt()  # (gh, gw)
    dots, norm = dots.reshape(c.shape[0], -1), norm.reshape(-1)
    if c.shape[0] >= 2:
        top = torch.topk(dots, 2, dim=0)
        return top.indices[0], top.values[0] / norm, (top.values[0] - top.values[1]) / norm
    return torch.zeros(dots.shape[1], dtype=torch.int64, device=dev), dots[0] / norm, dots[0] / norm + 1.0
