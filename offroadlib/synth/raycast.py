"""Vectorised ray casting against the world's heightfield (shared by the camera and the LiDAR).

Rays march with geometrically growing steps (so the step stays a fixed fraction of the distance,
like the pixel footprint), keep only the rays still in flight, and refine each first crossing by
bisection. All rays of a frame advance together: no Python loop per ray.
"""
from __future__ import annotations

import numpy as np

from .world import World

__all__ = ["cast_rays"]


def cast_rays(world: World, origin: np.ndarray, dirs: np.ndarray, t_min: float = 0.3, t_max: float = 120.0,
              growth: float = 1.03, refine: int = 6, chunk: int = 8) -> np.ndarray:
    """Distance to the first surface hit along each ray.

    Args:
        world: the heightfield.
        origin: ``(3,)`` world position of the sensor.
        dirs: ``(N, 3)`` unit ray directions in the world frame.
        t_min, t_max: range limits in metres.
        growth: step ratio (step = (growth - 1) * t).
        refine: bisection iterations on the bracketing step.
        chunk: steps between compactions of the in-flight set.

    Returns:
        ``(N,)`` float32 distances, ``inf`` where nothing is hit within ``t_max`` (sky, out of range).
    """
    dirs = np.asarray(dirs, np.float32)
    o = np.asarray(origin, np.float32)
    n = dirs.shape[0]
    ts = t_min * growth ** np.arange(int(np.ceil(np.log(t_max / t_min) / np.log(growth))) + 1)
    ts = np.minimum(ts, t_max).astype(np.float32)
    zmax = float(world.height.max())
    out = np.full(n, np.inf, np.float32)
    alive = np.arange(n)
    d = dirs
    lo = np.zeros(n, np.float32)
    hi = np.zeros(n, np.float32)
    found = np.zeros(n, bool)
    i = 0
    while i < len(ts) and alive.size:
        block = ts[i:i + chunk]
        dd = d[alive]
        # (S, M) sample points of the in-flight rays
        px = o[0] + block[:, None] * dd[None, :, 0]
        py = o[1] + block[:, None] * dd[None, :, 1]
        pz = o[2] + block[:, None] * dd[None, :, 2]
        h = world.height_at(px.ravel(), py.ravel(), bilinear=False).reshape(px.shape)
        below = pz <= h
        hit = below.any(0)
        first = below.argmax(0)
        if hit.any():
            idx = alive[hit]
            f = first[hit]
            gi = i + f
            hi[idx] = ts[gi]
            lo[idx] = np.where(gi > 0, ts[np.maximum(gi - 1, 0)], 0.0)
            found[idx] = True
        gone = (pz[-1] > zmax) & (dd[:, 2] > 0)          # climbing above every surface
        gone |= ~np.isfinite(h[-1]) & (h[-1] < 0)         # left the grid
        alive = alive[~hit & ~gone]
        i += chunk
    idx = np.nonzero(found)[0]
    if idx.size:
        a, b, dd = lo[idx], hi[idx], d[idx]
        for _ in range(refine):
            m = 0.5 * (a + b)
            p = o[None, :] + m[:, None] * dd
            below = p[:, 2] <= world.height_at(p[:, 0], p[:, 1], bilinear=False)
            b = np.where(below, m, b)
            a = np.where(below, a, m)
        out[idx] = b
    return out
