"""Helpers of the world builder: the per-subset class layout, surface normals and cast shadows."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .styles import CLASS_IDS as C
from .styles import Style

__all__ = ["layout", "smoothstep", "surface_normals", "cast_shadows"]


def smoothstep(a: float, b: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def layout(style: Style, d: np.ndarray, along: np.ndarray, hw: np.ndarray, n: dict, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Class grid ``(R, Cn)`` uint8, tree-zone mask and bush-zone mask from the lateral distance ``d`` to the
    road centre, the half width ``hw`` and noise fields ``n``."""
    ad = np.abs(d)
    cls = np.full(d.shape, C["grass"], np.uint8)
    road = ad < hw
    shoulder = (ad >= hw) & (ad < hw + 0.6 + 0.4 * n["a"])
    s = style.name
    if s == "A":
        surface = np.where(n["along"] > 0.3, C["paved_road"], C["hard_earth"])
        cls[road] = surface[road]
        cls[shoulder] = np.where(n["b"][shoulder] > 0.0, C["soft_earth"], C["grass"])
        cls[shoulder & (n["f"] > 1.6)] = C["stones"]
        bush = (ad > hw + 0.9 + 0.5 * n["a"]) & (n["c"] > -0.6)
        trees = ad > hw + 5.0
        cls[road & (n["f"] > 1.7)] = C["mud"]          # puddles on the road
    elif s == "B":
        surface = np.where(n["along"] > -0.6, C["paved_road"], C["hard_earth"])
        cls[road] = surface[road]
        cls[shoulder] = C["hard_earth"]
        field_ = ~road & ~shoulder
        cls[field_ & (n["b"] > 0.9)] = C["soft_earth"]
        cls[field_ & (n["f"] > 1.9)] = C["stones"]
        cls[(ad > hw) & (ad < hw + 3) & (n["e"] > 1.4)] = C["mud"]
        bush = (ad > hw + 4.0) & (n["c"] > 1.0)
        trees = ad > hw + 14.0
    else:  # C: woodland paths and flatland without road structure
        flat = n["along"] > 0.5                           # segments of open flatland
        cls[:] = np.where(n["b"] > np.where(flat, 0.5, -0.4), C["soft_earth"], C["grass"])   # leaves / grass
        path = road & ~flat
        cls[path] = np.where(n["e"][path] > 0.6, C["mud"], C["hard_earth"])
        cls[flat & (n["e"] > 0.8)] = C["mud"]
        cls[flat & (n["a"] > 1.3) & (n["e"] <= 0.8)] = C["hard_earth"]   # bare patches in the open
        cls[(~road) & (n["f"] > 1.8)] = C["stones"]      # fallen wood and mossy stones
        bush = (~flat) & (ad > hw + 0.8) & (n["c"] > 0.2)
        bush |= flat & (ad > hw + 6) & (n["c"] > 1.5)
        trees = ((~flat) & (ad > hw + 1.8)) | (flat & (ad > 20))
    return cls, trees, bush


def surface_normals(h: np.ndarray, res: float) -> np.ndarray:
    """Unit normals ``(R, Cn, 3)`` float32 of a heightfield ``(R, Cn)``."""
    gy, gx = np.gradient(h.astype(np.float32), res)
    nrm = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return nrm.astype(np.float32)


def cast_shadows(top: np.ndarray, floor: np.ndarray, res: float, style: Style, reach: float = 25.0) -> np.ndarray:
    """Sunlight factor ``(R, Cn)`` float32 of the floor: 0 where the top surface blocks the sun.

    Marches every cell towards the sun at once (whole-grid shifts, growing strides), then softens the edge.
    """
    el, az = np.deg2rad(style.sun_elevation), np.deg2rad(style.sun_azimuth)
    dx, dy, tan_el = np.cos(az), np.sin(az), np.tan(el)
    R, Cn = top.shape
    lit = np.ones(top.shape, bool)
    dist = 0.3
    while dist < reach:
        sc, sr = int(round(dist * dx / res)), int(round(dist * dy / res))
        ray_z = floor + 0.05 + dist * tan_el
        # occluder height at (r + sr, c + sc) for every cell (r, c); outside the grid: no occluder
        occ = np.full(top.shape, -np.inf, np.float32)
        r0, r1 = max(0, -sr), min(R, R - sr)
        c0, c1 = max(0, -sc), min(Cn, Cn - sc)
        if r1 > r0 and c1 > c0:
            occ[r0:r1, c0:c1] = top[r0 + sr:r1 + sr, c0 + sc:c1 + sc]
        lit &= occ <= ray_z
        dist *= 1.12
    return ndimage.gaussian_filter(lit.astype(np.float32), 1.2)
