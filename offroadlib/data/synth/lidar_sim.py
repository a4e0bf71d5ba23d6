"""A spinning multi-beam LiDAR ray-cast against the same world as the camera.

Default: 32 beams from -25 to +15 degrees elevation, 1024 azimuths, 60 m range limit, 1.5 cm range noise,
0.5 % dropouts (90 % on still water); intensity from a per-class reflectivity and the incidence angle.
Points are returned in
the LiDAR frame (x forward, y left, z up) with their ground-truth class.
"""
from __future__ import annotations

import numpy as np

from .raycast import cast_rays
from .styles import CLASS_IDS
from .world import World

__all__ = ["beam_directions", "simulate_scan", "REFLECTIVITY"]

REFLECTIVITY = {"paved_road": 0.15, "hard_earth": 0.35, "soft_earth": 0.30, "grass": 0.55, "bush": 0.5,
                "tree": 0.45, "stones": 0.4, "mud": 0.08}
_REFL = np.zeros(256, np.float32)
for _n, _v in REFLECTIVITY.items():
    _REFL[CLASS_IDS[_n]] = _v


def beam_directions(beams: int = 32, azimuths: int = 1024, fov: tuple[float, float] = (-25.0, 15.0)) -> np.ndarray:
    """Unit directions ``(beams * azimuths, 3)`` float32 in the LiDAR frame, beam-major.

    Examples:
        >>> d = beam_directions(4, 8)
        >>> d.shape, bool(np.allclose(np.linalg.norm(d, axis=1), 1))
        ((32, 3), True)
    """
    el = np.deg2rad(np.linspace(fov[0], fov[1], beams))
    az = np.arange(azimuths) * (2 * np.pi / azimuths)
    e, a = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3).astype(np.float32)


def simulate_scan(world: World, world_from_lidar: np.ndarray, rng: np.random.Generator, beams: int = 32,
                  azimuths: int = 1024, max_range: float = 60.0, range_noise: float = 0.015,
                  dropout: float = 0.005, water_dropout: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """One scan.

    Returns:
        points ``(N, 4)`` float32 ``x y z intensity`` in the LiDAR frame, labels ``(N,)`` int32 class ids.
    """
    d_l = beam_directions(beams, azimuths)
    rot = world_from_lidar[:3, :3].astype(np.float32)
    o = world_from_lidar[:3, 3].astype(np.float32)
    d_w = d_l @ rot.T
    t = cast_rays(world, o, d_w, t_min=0.8, t_max=max_range, growth=1.02)
    hit = np.isfinite(t)
    t, d_l, d_w = t[hit], d_l[hit], d_w[hit]
    p = o[None] + t[:, None] * d_w
    r, c, _ = world.cell(p[:, 0], p[:, 1])
    # dropouts; still water is a mirror: most beams on a puddle return nothing
    keep = rng.random(t.shape) >= np.where(world.puddle[r, c], water_dropout, dropout)
    t, d_l, d_w, p, r, c = t[keep], d_l[keep], d_w[keep], p[keep], r[keep], c[keep]
    cls, nrm, _, _, _ = world.surface(p)
    cls = cls.astype(np.int32)
    cos_inc = np.abs((nrm * d_w).sum(1))
    inten = _REFL[cls] * (0.3 + 0.7 * cos_inc) * np.exp(-t / 200.0)
    inten = np.clip(inten + rng.normal(0, 0.02, inten.shape), 0, 1)
    tn = t + rng.normal(0, range_noise, t.shape)
    pts = np.concatenate([d_l * tn[:, None], inten[:, None]], 1).astype(np.float32)
    return pts, cls
