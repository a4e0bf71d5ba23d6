"""Procedural noise and photographic texture bank for the synthetic world.

Textures are the CC0 photographs that scikit-image bundles (``grass``, ``gravel``, ``brick``, ``moon``,
``coffee``, ``immunohistochemistry``, ``camera``...), turned into zero-mean luminance detail, mixed with
multi-octave noise and stored as a mip pyramid so that distant ground is filtered, not aliased.
Colour comes later (per subset palette, see :mod:`offroadlib.data.synth.world`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

__all__ = ["fractal_noise", "Texture", "texture_bank", "TEXTURE_SOURCES"]


def fractal_noise(shape: tuple[int, int], rng: np.random.Generator, cell: float, octaves: int = 4,
                  persistence: float = 0.5) -> np.ndarray:
    """Multi-octave value noise ``(H, W)`` float32, roughly zero mean and unit std.

    Each octave is a coarse random grid (one value per ``cell`` pixels, halving per octave) upsampled
    by cubic spline interpolation; amplitudes fall by ``persistence`` per octave.

    Examples:
        >>> n = fractal_noise((64, 80), np.random.default_rng(0), cell=16)
        >>> n.shape, n.dtype, bool(abs(float(n.mean())) < 0.5), bool(0.5 < float(n.std()) < 1.5)
        ((64, 80), dtype('float32'), True, True)
    """
    h, w = shape
    cell = max(float(cell), 1.0)
    octaves = max(1, min(int(octaves), int(np.floor(np.log2(cell))) + 1))
    fine = cell / 2 ** (octaves - 1)                     # cell of the finest octave (>= 1 pixel)
    gh, gw = int(np.ceil(h / fine)) + 4, int(np.ceil(w / fine)) + 4
    acc = np.zeros((gh, gw), np.float32)
    amp = 1.0
    for k in range(octaves):                             # coarse octaves summed on the finest octave's grid
        f = 2 ** (octaves - 1 - k)
        grid = rng.standard_normal((int(np.ceil(gh / f)) + 3, int(np.ceil(gw / f)) + 3)).astype(np.float32)
        up = ndimage.zoom(grid, f, order=3, prefilter=False, grid_mode=False) if f > 1 else grid
        acc += amp * up[:gh, :gw]
        amp *= persistence
    out = ndimage.zoom(acc, fine, order=3, prefilter=False, grid_mode=False)[:h, :w] if fine > 1 else acc[:h, :w]
    out = np.ascontiguousarray(out, dtype=np.float32)
    s = float(out.std())
    return (out - out.mean()) / (s if s > 0 else 1.0)


# class name -> (skimage.data function, crop [y0, y1, x0, x1] or None, rotate 90 deg k times)
TEXTURE_SOURCES: dict[str, tuple[str, tuple[int, int, int, int] | None, int]] = {
    "paved_road": ("gravel", None, 0),
    "hard_earth": ("moon", None, 1),
    "soft_earth": ("coffee", (0, 400, 0, 400), 0),
    "grass": ("grass", None, 0),
    "bush": ("immunohistochemistry", None, 0),
    "tree": ("grass", None, 1),
    "bark": ("brick", None, 1),
    "stones": ("gravel", None, 2),
    "mud": ("moon", None, 3),
    "sky": ("camera", (0, 200, 0, 512), 0),
}


@dataclass(frozen=True)
class Texture:
    """A luminance-detail mip pyramid: ``levels[k]`` is ``(S / 2**k, S / 2**k)`` float32, zero mean,
    unit std at level 0 (blurred levels have smaller std, as filtering should)."""

    levels: tuple[np.ndarray, ...]

    @property
    def size(self) -> int:
        return int(self.levels[0].shape[0])

    def sample(self, u: np.ndarray, v: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Nearest-texel lookup with wrap-around. ``u, v`` (N,) in level-0 texels, ``level`` (N,) int.

        Returns:
            (N,) float32 detail values.
        """
        out = np.empty(u.shape, np.float32)
        for k, img in enumerate(self.levels):
            sel = level == k
            if not sel.any():
                continue
            n = img.shape[0]
            s = 2.0 ** k
            iu = np.floor(u[sel] / s).astype(np.int64) % n
            iv = np.floor(v[sel] / s).astype(np.int64) % n
            out[sel] = img[iv, iu]
        return out


def _luminance(name: str, crop: tuple[int, int, int, int] | None, rot: int) -> np.ndarray:
    from skimage import data
    from skimage.color import rgb2gray

    img = np.asarray(getattr(data, name)())
    img = rgb2gray(img) if img.ndim == 3 else img.astype(np.float64) / 255.0
    if crop is not None:
        img = img[crop[0]:crop[1], crop[2]:crop[3]]
    img = np.rot90(img, rot)
    # square, power-of-two 256 px tile
    from skimage.transform import resize

    return resize(img, (256, 256), anti_aliasing=True).astype(np.float32)


def _seamless(img: np.ndarray) -> np.ndarray:
    """Blend a tile with its half-shifted copy so that wrap-around seams disappear."""
    n = img.shape[0]
    r = np.abs(np.linspace(-1, 1, n, dtype=np.float32))
    wgt = np.minimum(1 - r[:, None], 1 - r[None, :])  # 0 at the borders, 1 in the centre
    shifted = np.roll(img, (n // 2, n // 2), axis=(0, 1))
    ws = np.roll(wgt, (n // 2, n // 2), axis=(0, 1))
    return (img * wgt + shifted * ws) / np.maximum(wgt + ws, 1e-6)


@lru_cache(maxsize=4)
def texture_bank(seed: int = 0, levels: int = 6) -> dict[str, Texture]:
    """Build the texture bank (cached): class name -> :class:`Texture`.

    Each tile is the photograph's high-pass luminance (local mean removed), made seamless, mixed with
    20 % fractal noise of the same seed, normalised to unit std; coarser levels are Gaussian-blurred
    and decimated by 2.
    """
    rng = np.random.default_rng(seed)
    bank = {}
    for cls, (src, crop, rot) in TEXTURE_SOURCES.items():
        lum = _luminance(src, crop, rot)
        detail = lum - ndimage.gaussian_filter(lum, 24, mode="wrap")
        detail = _seamless(detail)
        detail = (detail - detail.mean()) / (detail.std() + 1e-6)
        detail = 0.8 * detail + 0.2 * fractal_noise(detail.shape, rng, cell=32)
        detail = ((detail - detail.mean()) / (detail.std() + 1e-6)).astype(np.float32)
        pyr = [detail]
        for _ in range(levels - 1):
            nxt = ndimage.gaussian_filter(pyr[-1], 1.0, mode="wrap")[::2, ::2]
            pyr.append(np.ascontiguousarray(nxt, dtype=np.float32))
        bank[cls] = Texture(tuple(pyr))
    return bank
