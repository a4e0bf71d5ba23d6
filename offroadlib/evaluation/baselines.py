"""The two baselines the learned encoder must beat (same K-means + argmax-cosine pipeline).

(a) :func:`random_encoder`: the paper's encoder with random, untrained weights (seeded). Any gain
    of the trained model over it is due to contrastive training, not to the architecture.
(b) :class:`HandcraftedEmbed` (:func:`handcrafted_embed_fn`): hand-made colour and texture
    statistics of the same foreground / background windows the encoder sees:

    * CIE Lab mean and standard deviation per channel (6 values) of the foreground window and of
      the background window (side ``bg_scale * fg_size``, same centre);
    * the histogram of uniform LBP codes (``skimage.feature.local_binary_pattern``, P = 8, R = 1:
      P + 2 = 10 bins) over each window.

    That is 32 values (16 without background). Per-pixel Lab and LBP codes are computed once per
    image; per-window sums come from integral images of the planes ``L, a, b, L^2, a^2, b^2``
    (float64) and of the one-hot LBP planes (int32, exact counts): 4 look-ups per window, no loop
    over windows (about 0.2 s per 688x550 image, then ~1 us per window). Windows that leave
    the image are mirrored at the border (symmetric padding), as :func:`offroadlib.method.patches.compose`
    does for the encoder. Features are standardised (per-feature mean and std, fitted on training
    windows with :meth:`HandcraftedEmbed.fit`, else nominal constants) and L2-normalised.
"""
from __future__ import annotations

import hashlib
from typing import Optional, Sequence

import numpy as np
import torch

from ..checks import check_shape
from ..errors import fail

__all__ = ["random_encoder", "random_init_embed_fn", "HandcraftedEmbed", "handcrafted_embed_fn"]


def random_encoder(cfg=None, seed: int = 0):
    """An untrained :class:`~offroadlib.method.encoder.PatchEncoder` with seeded weights, in eval mode.

    Args:
        cfg: an :class:`~offroadlib.config.EncoderConfig` (or a ``TrainConfig``: architecture,
            channels, dim, width, input size); default ``EncoderConfig()``.
        seed: weight seed (the global torch RNG is left untouched).

    Examples:
        >>> a, b = random_encoder(seed=1), random_encoder(seed=1)
        >>> bool(torch.equal(a.head.weight, b.head.weight)), a.training
        (True, False)
    """
    from ..config import EncoderConfig
    from ..method.encoder import build_model

    cfg = EncoderConfig() if cfg is None else cfg
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        model = build_model(cfg)
    return model.eval()


def random_init_embed_fn(cfg=None, seed: int = 0, batch: int = 4096):
    """Baseline (a) as an :data:`~offroadlib.inference.segment.EmbedFn`: :func:`random_encoder` wrapped by
    :func:`offroadlib.method.embed.encoder_embed_fn` (same window composition as the trained model)."""
    from ..config import EncoderConfig
    from ..method.embed import encoder_embed_fn

    cfg = EncoderConfig() if cfg is None else cfg
    return encoder_embed_fn(random_encoder(cfg, seed), cfg, batch)


def _window_bounds(c: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel range ``[start, start + size)`` of windows of side ``size`` centred at ``c`` (pixel centres)."""
    start = np.floor(c + 0.5 - size / 2.0).astype(np.int64)
    return start, start + size


class HandcraftedEmbed:
    """Callable :data:`~offroadlib.inference.segment.EmbedFn`: ``(image (H, W, 3) uint8, centers (N, 2)) -> (N, F)``.

    Args:
        fg_size: foreground window side in pixels (rounded to an integer).
        bg_scale: background side / foreground side, or None (foreground only, F = 16).
        lbp_points, lbp_radius: uniform LBP parameters (``lbp_points + 2`` histogram bins).

    Examples:
        >>> rng = np.random.default_rng(0)
        >>> img = rng.integers(0, 256, (64, 80, 3), dtype=np.uint8)
        >>> f = HandcraftedEmbed(fg_size=16, bg_scale=2.0)
        >>> z = f(img, np.array([[10.0, 10.0], [40.0, 30.0], [79.0, 63.0]]))
        >>> z.shape, bool(np.allclose(np.linalg.norm(z, axis=1), 1, atol=1e-5))
        ((3, 32), True)
    """

    def __init__(self, fg_size: float = 32, bg_scale: Optional[float] = 4.0, lbp_points: int = 8,
                 lbp_radius: float = 1.0) -> None:
        if not fg_size >= 1 or (bg_scale is not None and not bg_scale >= 1) or lbp_points < 1 or not lbp_radius > 0:
            raise fail(f"need fg_size >= 1, bg_scale >= 1 or None, lbp_points >= 1, lbp_radius > 0; got "
                       f"{fg_size}, {bg_scale}, {lbp_points}, {lbp_radius}")
        self.fg_size = int(round(fg_size))
        self.bg_size = None if bg_scale is None else int(round(fg_size * bg_scale))
        self.bg_scale = bg_scale
        self.lbp_points, self.lbp_radius = int(lbp_points), float(lbp_radius)
        self.n_bins = self.lbp_points + 2
        n = 6 + self.n_bins
        self.dim = n * (1 if bg_scale is None else 2)
        # nominal standardisation (used until fit): Lab means/stds and a uniform histogram
        mean = np.r_[50.0, 0, 0, 10, 5, 5, np.full(self.n_bins, 1.0 / self.n_bins)]
        std = np.r_[25.0, 15, 15, 8, 4, 4, np.full(self.n_bins, 1.0 / self.n_bins)]
        reps = self.dim // n
        self.mean, self.std = np.tile(mean, reps), np.tile(std, reps)
        self.fitted = False
        self._cache: tuple | None = None  # (image key, (col, hist, pad)): one image

    # -- per-image planes ----------------------------------------------------------------------
    def _integral(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Integral images of the symmetric-padded planes (pad p): Lab and Lab^2 ``(H + 2p + 1,
        W + 2p + 1, 6)`` float64, LBP one-hot counts ``(..., bins)`` int32 (exact), and p."""
        key = hashlib.blake2b(np.ascontiguousarray(image).tobytes(), digest_size=16).digest() + bytes(str(image.shape), "ascii")
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        from skimage.color import rgb2gray, rgb2lab
        from skimage.feature import local_binary_pattern

        h, w = image.shape[:2]
        pad = (self.bg_size or self.fg_size) // 2 + 2
        rows = np.pad(np.arange(h), pad, mode="symmetric")                   # mirror at the border
        cols = np.pad(np.arange(w), pad, mode="symmetric")
        lab = rgb2lab(image)[rows[:, None], cols[None, :]]                    # (Hp, Wp, 3)
        grey = np.round(rgb2gray(image) * 255).astype(np.uint8)
        codes = local_binary_pattern(grey, self.lbp_points, self.lbp_radius, method="uniform")
        codes = np.clip(codes.astype(np.int64), 0, self.n_bins - 1)[rows[:, None], cols[None, :]]
        hp, wp = len(rows), len(cols)
        col = np.zeros((hp + 1, wp + 1, 6), np.float64)
        col[1:, 1:, :3] = lab
        col[1:, 1:, 3:] = lab * lab
        hist = np.zeros((hp + 1, wp + 1, self.n_bins), np.int32)
        hist[1:, 1:] = codes[..., None] == np.arange(self.n_bins)
        for a in (col, hist):
            np.cumsum(a, axis=0, out=a)
            np.cumsum(a, axis=1, out=a)
        self._cache = (key, (col, hist, pad))
        return col, hist, pad

    @staticmethod
    def _box_sum(ii: np.ndarray, y0, y1, x0, x1) -> np.ndarray:
        return ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0]

    def _window_stats(self, col: np.ndarray, hist: np.ndarray, pad: int, centers: np.ndarray, size: int) -> np.ndarray:
        """``(N, 6 + bins)``: Lab mean, Lab std, LBP histogram of windows of side ``size``."""
        hmax, wmax = col.shape[0] - 1, col.shape[1] - 1
        x0, x1 = _window_bounds(centers[:, 0], size)
        y0, y1 = _window_bounds(centers[:, 1], size)
        x0, x1 = np.clip(x0 + pad, 0, wmax), np.clip(x1 + pad, 0, wmax)
        y0, y1 = np.clip(y0 + pad, 0, hmax), np.clip(y1 + pad, 0, hmax)
        area = np.maximum((x1 - x0) * (y1 - y0), 1)[:, None].astype(np.float64)
        m = self._box_sum(col, y0, y1, x0, x1) / area                          # (N, 6)
        std = np.sqrt(np.maximum(m[:, 3:] - m[:, :3] ** 2, 0.0))
        return np.concatenate([m[:, :3], std, self._box_sum(hist, y0, y1, x0, x1) / area], axis=1)

    def raw(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """Unstandardised features ``(N, F)`` float64 (see the module docstring for the layout)."""
        image = np.asarray(image)
        check_shape(image, ("H", "W", 3), "image")
        centers = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
        col, hist, pad = self._integral(image)
        parts = [self._window_stats(col, hist, pad, centers, self.fg_size)]
        if self.bg_size is not None:
            parts.append(self._window_stats(col, hist, pad, centers, self.bg_size))
        return np.concatenate(parts, axis=1)

    def fit(self, images: Sequence[np.ndarray], centers: Sequence[np.ndarray]) -> "HandcraftedEmbed":
        """Fit the per-feature mean and std on training windows (one ``(N_i, 2)`` array per image)."""
        if len(images) != len(centers) or not images:
            raise fail(f"fit needs one centers array per image, got {len(images)} images, {len(centers)} arrays")
        f = np.concatenate([self.raw(im, c) for im, c in zip(images, centers)])  # one call per image
        if len(f) < 2:
            raise fail(f"fit needs at least 2 windows, got {len(f)}")
        self.mean, self.std = f.mean(0), np.maximum(f.std(0), 1e-6)
        self.fitted = True
        return self

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """L2-normalised standardised features ``(N, F)`` float32."""
        z = (self.raw(image, centers) - self.mean) / self.std
        z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
        return z.astype(np.float32)


def handcrafted_embed_fn(fg_size: float = 32, bg_scale: Optional[float] = 4.0, **kw) -> HandcraftedEmbed:
    """The hand-made-feature :data:`~offroadlib.inference.segment.EmbedFn` (call ``.fit`` on training windows)."""
    return HandcraftedEmbed(fg_size=fg_size, bg_scale=bg_scale, **kw)
