"""Camera rendering of the synthetic world by ray casting through a pinhole camera.

Per pixel: the first hit of its ray on the heightfield (:func:`~offroadlib.data.synth.raycast.cast_rays`);
albedo = class tint pair mixed by a world noise field, modulated by the class's photographic texture
sampled in world coordinates (so texture scale recedes with perspective) at the mip level of the pixel
footprint; Lambert shading from bilinear surface normals and the subset's sun, ambient light; puddles
mirror the sky; aerial haze; sky with clouds above the horizon; then a camera response (exposure,
gamma, vignetting, slight optical blur, read noise).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import ndimage

from .raycast import cast_rays
from .styles import CLASS_IDS, SKY_ID, TEXEL, Style
from .textures import fractal_noise, texture_bank
from .world import World

__all__ = ["pixel_rays", "render_frame", "sun_direction", "world_from_sensor"]

_NAMES = {v: k for k, v in CLASS_IDS.items()}
_BARK = 1000                                                  # material id of tree trunks (class stays 'tree')
_RAISED = np.array([CLASS_IDS["bush"], CLASS_IDS["tree"]])   # classes whose sides get side-mapped texture


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Unit ray directions ``(H * W, 3)`` float32 in the camera frame (x right, y down, z forward),
    row-major over pixels; pixel (u, v) = (column, row) has its centre at ``K^-1 [u, v, 1]``."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=0)
    d = np.linalg.solve(K, pix).T
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def world_from_sensor(world_from_vehicle: np.ndarray, sensor_from_vehicle: np.ndarray) -> np.ndarray:
    """``world_from_sensor = world_from_vehicle @ inv(sensor_from_vehicle)``, ``(4, 4)``."""
    return world_from_vehicle @ np.linalg.inv(sensor_from_vehicle)


def sun_direction(style: Style) -> np.ndarray:
    """Unit vector ``(3,)`` towards the sun in the world frame."""
    el, az = np.deg2rad(style.sun_elevation), np.deg2rad(style.sun_azimuth)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], np.float32)


@lru_cache(maxsize=4)
def _cloud_tile(seed: int) -> np.ndarray:
    from .textures import _seamless

    tile = _seamless(fractal_noise((256, 256), np.random.default_rng([seed, 11]), cell=64, octaves=5))
    return (tile - tile.mean()) / tile.std()


def _sky(style: Style, d: np.ndarray, seed: int) -> np.ndarray:
    """Sky radiance ``(N, 3)`` for world directions ``d`` ``(N, 3)``."""
    e = np.clip(d[:, 2], 0.0, 1.0)
    hor, zen = np.asarray(style.sky_horizon, np.float32), np.asarray(style.sky_zenith, np.float32)
    col = hor + (zen - hor) * np.sqrt(e)[:, None]
    tile = _cloud_tile(seed)
    s = 40.0 / (e + 0.08)
    iu = np.floor(d[:, 0] * s).astype(np.int64) % 256
    iv = np.floor(d[:, 1] * s).astype(np.int64) % 256
    c = np.clip((tile[iv, iu] - (1.2 - 2.4 * style.clouds)) * 0.8, 0, 1)[:, None]
    return col * (1 - c) + c * (0.95 * hor + 0.05)


def _albedo(world: World, style: Style, cls: np.ndarray, p: np.ndarray, nrm: np.ndarray, t: np.ndarray,
            fx: float, cos_inc: np.ndarray, on_floor: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Albedo ``(N, 3)`` at hit points ``p`` ``(N, 3)`` of classes ``cls`` ``(N,)`` (trunks get bark)."""
    bank = texture_bank(0)
    tone = world.tone[r, c]                                     # (N, 2) low / high frequency fields
    out = np.zeros((cls.size, 3), np.float32)
    side = (nrm[:, 2] < 0.55) & np.isin(cls, _RAISED)          # vegetation sides: texture on (x + y, z)
    above = p[:, 2] - world.ground[r, c]
    mat = cls.astype(np.int16)
    mat[(cls == CLASS_IDS["tree"]) & on_floor] = _BARK           # trunks
    for m_id in np.unique(mat):
        name = "bark" if m_id == _BARK else _NAMES[int(m_id)]
        sel = mat == m_id
        a, b = (np.asarray(x, np.float32) for x in style.tints[name])
        texel = TEXEL[name]
        ps = p[sel]
        u = np.where(side[sel], ps[:, 0] + ps[:, 1], ps[:, 0]) / texel
        v = np.where(side[sel], -ps[:, 2], ps[:, 1]) / texel
        tex = bank[name]
        foot = t[sel] / fx / np.maximum(cos_inc[sel], 0.15)
        level = np.clip(np.round(np.log2(np.maximum(foot / texel, 1e-6))), 0, len(tex.levels) - 1).astype(np.int64)
        detail = tex.sample(u, v, level)
        mix = 1 / (1 + np.exp(-2.0 * tone[sel, 0]))
        base = a[None] * (1 - mix[:, None]) + b[None] * mix[:, None]
        k = style.contrast[name]
        val = base * np.clip(1 + k * detail + 0.15 * tone[sel, 1], 0.2, 2.5)[:, None]
        if name == "bush":                                      # darker deep inside, near the ground
            val *= (0.55 + 0.45 * np.clip(above[sel], 0, 1))[:, None]
        out[sel] = val
    return out


def _cast_coarse_to_fine(world: World, o: np.ndarray, d: np.ndarray, width: int, height: int,
                         t_min: float = 1.0, t_max: float = 120.0) -> np.ndarray:
    """Ray distances ``(H * W,)``: every second pixel's ray marches from ``t_min``; every pixel then marches from
    0.7 x the nearest hit among the 3 x 3 coarse rays around it (sky where all of them are sky)."""
    grid = d.reshape(height, width, 3)
    coarse = grid[::2, ::2].reshape(-1, 3)
    tc = cast_rays(world, o, coarse, t_min=t_min, t_max=t_max, refine=0).reshape((height + 1) // 2, (width + 1) // 2)
    near = ndimage.minimum_filter(tc, size=3, mode="nearest")
    near = np.repeat(np.repeat(near, 2, 0), 2, 1)[:height, :width].ravel()
    t = np.full(d.shape[0], np.inf, np.float32)
    todo = np.isfinite(near)
    t[todo] = cast_rays(world, o, d[todo], t_min=np.maximum(0.7 * near[todo], t_min), t_max=t_max, refine=5)
    return t


def render_frame(world: World, K: np.ndarray, world_from_camera: np.ndarray, width: int, height: int,
                 rng: np.random.Generator, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render one frame.

    Args:
        world: the world to render.
        K: ``(3, 3)`` intrinsics.
        world_from_camera: ``(4, 4)`` camera pose (camera frame x right, y down, z forward).
        width, height: image size.
        rng: draws the camera noise and the exposure jitter.
        seed: world seed (for the cloud tile).

    Returns:
        image ``(H, W, 3)`` uint8, class mask ``(H, W)`` uint8 (sky = 255), range ``(H, W)`` float32 m (inf: sky).
    """
    style = world.style
    d = pixel_rays(K, width, height) @ world_from_camera[:3, :3].T.astype(np.float32)
    o = world_from_camera[:3, 3].astype(np.float32)
    t = _cast_coarse_to_fine(world, o, d, width, height)
    hit = np.isfinite(t)
    img = np.zeros((d.shape[0], 3), np.float32)
    mask = np.full(d.shape[0], SKY_ID, np.uint8)
    sky_col = _sky(style, d[~hit], seed)
    img[~hit] = sky_col
    th = t[hit]
    p = o[None] + th[:, None] * d[hit]
    cls, nrm, on_floor, r, c = world.surface(p)
    mask[hit] = cls
    cos_inc = np.abs((nrm * d[hit]).sum(1))
    alb = _albedo(world, style, cls, p, nrm, th, float(K[0, 0]), cos_inc, on_floor, r, c)
    sun = sun_direction(style)
    diff = np.clip(nrm @ sun, 0, 1)
    sunlit = np.where(on_floor, world.shade[r, c], 1.0) * diff
    light = style.ambient * (0.75 + 0.25 * nrm[:, 2:3]) + (1 - style.ambient) * sunlit[:, None] * np.asarray(
        style.sun_rgb, np.float32)[None]
    col = alb * light * 1.9
    pud = world.puddle[r, c]
    if pud.any():
        refl = d[hit][pud] * np.array([1, 1, -1], np.float32)
        col[pud] = 0.45 * col[pud] + 0.55 * _sky(style, refl, seed) * 0.8
    fog = np.exp(-th / style.haze)[:, None]
    col = col * fog + np.asarray(style.sky_horizon, np.float32)[None] * (1 - fog)
    img[hit] = col
    img = img.reshape(height, width, 3)
    # camera response
    exposure = style.exposure * float(np.exp(rng.normal(0, 0.12)))    # auto-exposure, passing clouds
    img = ndimage.gaussian_filter(img, (0.5, 0.5, 0))
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    rr = ((xx - width / 2) / width) ** 2 + ((yy - height / 2) / width) ** 2
    balance = np.exp(rng.normal(0, 0.04, 3)).astype(np.float32)        # white-balance jitter per frame
    img = img * exposure * balance * (1 - 0.8 * rr)[..., None]
    grey = img.mean(2, keepdims=True)
    img = grey + style.saturation * (img - grey)
    img = np.clip(img, 0, 1) ** (1 / 2.2) * 255
    img += rng.normal(0, style.noise_sigma, img.shape).astype(np.float32)
    return (np.clip(np.round(img), 0, 255).astype(np.uint8), mask.reshape(height, width),
            t.reshape(height, width))
