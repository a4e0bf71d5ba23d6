"""Vectorised ray casting against the world's heightfield (shared by the camera and the LiDAR).

Rays march with geometrically growing steps (so the step stays a fixed fraction of the distance,
like the pixel footprint), keep only the rays still in flight, and refine each first crossing by
bisection. All rays of a frame advance together: no Python loop per ray.
"""
from __future__ import annotations

import numpy as np

from .world import World

__all__ = ["cast_rays"]


def cast_rays(world: World, origin: np.ndarray, dirs: np.ndarray, t_min: float | np.ndarray = 0.3,
              t_max: float = 120.0, growth: float = 1.04, refine: int = 6, chunk: int = 8) -> np.ndarray:
    """Distance to the first surface hit along each ray.

    Args:
        world: the heightfield.
        origin: ``(3,)`` world position of the sensor.
        dirs: ``(N, 3)`` unit ray directions in the world frame.
        t_min, t_max: range limits in metres; ``t_min`` may be per ray ``(N,)`` (where marching starts).
        growth: step ratio (step = (growth - 1) * t).
        refine: bisection iterations on the bracketing step (against the bilinear top surface,
            so silhouettes and ground are smooth rather than stepped by grid cells).
        chunk: steps between compactions of the in-flight set.

    Returns:
        ``(N,)`` float32 distances, ``inf`` where nothing is hit within ``t_max`` (sky, out of range).
    """
    dirs = np.asarray(dirs, np.float32)
    o = np.asarray(origin, np.float32)
    n = dirs.shape[0]
    start = np.broadcast_to(np.asarray(t_min, np.float32), (n,))
    lo_t = float(start.min()) if n else 1.0
    # per-ray samples t = start * gk[k]
    gk = (growth ** np.arange(int(np.ceil(np.log(t_max / max(lo_t, 1e-3)) / np.log(growth))) + 1)).astype(np.float32)
    flat, flat_floor, flat_bottom, ncol, nrow = _padded(world)
    zmax = float(world.height.max())
    inv = np.float32(1.0 / world.res)
    ox = np.float32(world.origin[0]) - np.float32(world.res)   # one padding cell
    oy = np.float32(world.origin[1]) - np.float32(world.res)

    def index(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c = ((x - ox) * inv).astype(np.int32)
        r = ((y - oy) * inv).astype(np.int32)
        np.clip(c, 0, ncol - 1, out=c)
        np.clip(r, 0, nrow - 1, out=r)
        r *= ncol
        r += c
        return r

    def bilinear_top(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        fx = (x - ox) * inv - 0.5
        fy = (y - oy) * inv - 0.5
        c = np.clip(np.floor(fx), 0, ncol - 2).astype(np.int32)
        r = np.clip(np.floor(fy), 0, nrow - 2).astype(np.int32)
        ax, ay = np.clip(fx - c, 0, 1), np.clip(fy - r, 0, 1)
        i = r * ncol + c
        with np.errstate(invalid="ignore"):
            h = ((flat[i] * (1 - ax) + flat[i + 1] * ax) * (1 - ay)
                 + (flat[i + ncol] * (1 - ax) + flat[i + ncol + 1] * ax) * ay)
        return np.where(np.isnan(h), -np.inf, h)

    def solid(x: np.ndarray, y: np.ndarray, z: np.ndarray, smooth: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Inside-a-column flags and top heights (padding cells are -inf: never hit). ``smooth``: bilinear top."""
        idx = index(x, y)
        h = bilinear_top(x, y) if smooth else flat[idx]
        inside = z <= h
        k = np.nonzero(inside)                           # few samples: check the gap under crowns only there
        if k[0].size:
            zi, ii = z[k], idx[k]
            inside[k] = (zi >= flat_bottom[ii]) | (zi <= flat_floor[ii])
        return inside, h

    out = np.full(n, np.inf, np.float32)
    alive = np.arange(n)
    lo = np.zeros(n, np.float32)
    hi = np.zeros(n, np.float32)
    found = np.zeros(n, bool)
    i = 0
    while i < len(gk) and alive.size:
        sa = start[alive]
        block = np.minimum(gk[i:i + chunk, None] * sa[None, :], np.float32(t_max))    # (S, M)
        dd = dirs[alive]
        # (S, M) sample points of the in-flight rays
        below, h = solid(o[0] + block * dd[None, :, 0], o[1] + block * dd[None, :, 1], o[2] + block * dd[None, :, 2])
        hit = below.any(0)
        if hit.any():
            idx = alive[hit]
            gi = i + below[:, hit].argmax(0)
            hi[idx] = np.minimum(gk[gi] * sa[hit], t_max)
            lo[idx] = np.where(gi > 0, gk[np.maximum(gi - 1, 0)] * sa[hit], 0.0)
            found[idx] = True
        zl = o[2] + block[-1] * dd[:, 2]
        gone = ((zl > zmax) & (dd[:, 2] >= 0)) | np.isneginf(h[-1])   # above every surface, or off the grid
        gone |= block[-1] >= t_max
        alive = alive[~hit & ~gone]
        i += chunk
    idx = np.nonzero(found)[0]
    if idx.size:
        a, b, dd = lo[idx], hi[idx], dirs[idx]
        for _ in range(refine):
            m = 0.5 * (a + b)
            below = solid(o[0] + m * dd[:, 0], o[1] + m * dd[:, 1], o[2] + m * dd[:, 2], smooth=True)[0]
            b = np.where(below, m, b)
            a = np.where(below, a, m)
        out[idx] = b
    return out


def _padded(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Top, floor and bottom grids with a one-cell border of -inf, flattened (cached on the world)."""
    cache = getattr(world, "_padded_cache", None)
    if cache is None:
        g = [np.pad(a.astype(np.float32), 1, constant_values=-np.inf)
             for a in (world.height, world.floor, world.bottom)]
        cache = (g[0].ravel(), g[1].ravel(), g[2].ravel(), g[0].shape[1], g[0].shape[0])
        world._padded_cache = cache
    return cache
