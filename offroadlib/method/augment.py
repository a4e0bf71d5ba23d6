"""Augmentation of 6-channel samples with one parameter draw per sample for both halves (paper III-B3).

Random horizontal and vertical flips (the authors' code), random greyscale (p 0.2) and colour jitter of
brightness, contrast, saturation (0.4 each), hue optional (off by default, as in the paper; 0.4 in the
authors' code); optional, off by default: a quarter turn and a Gaussian blur (kornia's, after the colour).
The draw (:func:`draw_params`, seeded by a ``torch.Generator``) is kept apart from its application
(:func:`apply_params`), so a notebook can print exactly what was applied, and the foreground and
background of a sample always get the same transform: the sample is viewed as a 2-frame clip
``(B, 2, 3, S, S)`` and every per-sample parameter is broadcast over both frames (the same result as
kornia's ``VideoSequential(same_on_frame=True)``, but with explicit, replayable draws).
The pixel operations are kornia's (``kornia.enhance``: the same functions ``ColorJitter`` uses, with
torchvision semantics: multiplicative brightness, contrast about the mean grey, saturation against
the grey image); the colour steps run in a fixed order brightness, contrast, saturation, hue.
Works on CPU and CUDA tensors alike (parameters are drawn on the CPU and moved to the input's device).

Two implementations of the same draw (``impl``):

- ``"kornia"``: the reference. kornia's step functions, each clamping to [0, 1], about 15 full passes
  over the tensor (0.5 s for one training step's 576 samples of 6 x 64 x 64 on 2 CPU cores).
- ``"fused"`` (training's default): brightness, contrast, saturation and greyscale are all linear in
  RGB (contrast adds a per-image offset, the mean grey), so their composition is one per-image affine
  colour map ``y = M x + t``, ``M = c b (s I + (1 - s) 1 w^T)`` (``M = c b 1 w^T`` for greyscale),
  ``t = (1 - c) b mean(w^T x)``, with kornia's grey weights ``w``: one batched matrix product and one
  clamp (about 10x faster). It equals the reference wherever no intermediate value leaves [0, 1]
  (tested to 1e-5); where one does (a 1.4x brightness on a bright pixel), the reference clamps before
  the next step and the fused map only at the end. Hue (non-linear, off by default) runs kornia's.
"""
from __future__ import annotations

import math

import torch
from kornia import enhance, filters
from kornia.color import rgb_to_grayscale

from ..config import AUGMENT_IMPLS as IMPLS, AugmentConfig
from ..errors import OffroadError

__all__ = ["AugmentConfig", "draw_params", "apply_params", "augment", "IMPLS", "GREY_WEIGHTS"]

GREY_WEIGHTS = (0.299, 0.587, 0.114)  # kornia.color.rgb_to_grayscale's


def draw_params(batch: int, cfg: AugmentConfig, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """One parameter draw per sample, on the CPU.

    Returns:
        dict of ``(B,)`` tensors: ``hflip``, ``vflip``, ``rot90``, ``grey`` (bool), ``brightness``, ``contrast``,
        ``saturation`` (factors in [1 - s, 1 + s]), ``hue`` (turns in [-h, h]), ``blur`` (Gaussian sigma in input
        pixels). ``rot90`` and then ``blur`` are drawn after the others, each only when its setting is above 0, so
        the other draws are those of a config without them.

    Examples:
        >>> p = draw_params(3, AugmentConfig(), torch.Generator().manual_seed(0))
        >>> sorted(p), tuple(p["brightness"].shape)
        (['blur', 'brightness', 'contrast', 'grey', 'hflip', 'hue', 'rot90', 'saturation', 'vflip'], (3,))
    """
    u = torch.rand((7, batch), generator=generator)
    def fac(row: torch.Tensor, s: float) -> torch.Tensor:
        return 1.0 + (2.0 * row - 1.0) * s
    rot = torch.rand((batch,), generator=generator) < cfg.rot90 if cfg.rot90 > 0 else torch.zeros(batch, dtype=bool)
    blur = torch.rand((batch,), generator=generator) * cfg.blur if cfg.blur > 0 else torch.zeros(batch)
    return {
        "hflip": u[0] < cfg.hflip, "vflip": u[1] < cfg.vflip, "rot90": rot, "grey": u[2] < cfg.grey,
        "brightness": fac(u[3], cfg.brightness), "contrast": fac(u[4], cfg.contrast),
        "saturation": fac(u[5], cfg.saturation), "hue": (2.0 * u[6] - 1.0) * cfg.hue, "blur": blur,
    }


def _per_half(t: torch.Tensor, halves: int, dtype: torch.dtype) -> torch.Tensor:
    """A per-sample parameter ``(B,)`` broadcast over the sample's halves: ``(B * halves,)``."""
    return t[:, None].expand(t.shape[0], halves).reshape(-1).to(dtype)


def _flip_selected(v: torch.Tensor, p: dict[str, torch.Tensor]) -> torch.Tensor:
    """Flip, in place, the samples of ``v`` ``(B, halves, 3, S, S)`` selected by ``p["hflip"]`` /
    ``p["vflip"]``, then turn those of ``p["rot90"]`` (when given) a quarter counter-clockwise; both halves
    alike. Returns ``v``."""
    for key, dim in (("hflip", -1), ("vflip", -2)):
        sel = p[key].nonzero(as_tuple=True)[0]
        if sel.numel():
            v[sel] = v[sel].flip(dim)
    rot = p.get("rot90")  # absent from a parameter dict written before the quarter turn existed
    if rot is not None and bool(rot.any()):
        sel = rot.nonzero(as_tuple=True)[0]
        if v.shape[-1] != v.shape[-2]:
            raise OffroadError(f"a quarter turn needs square samples, got {v.shape[-2]}x{v.shape[-1]}")
        v[sel] = v[sel].rot90(1, (-2, -1))
    return v


def apply_params(x: torch.Tensor, params: dict[str, torch.Tensor], impl: str = "kornia") -> torch.Tensor:
    """Apply ``params`` to ``x`` ``(B, 3k, S, S)`` in [0, 1] (k = 1 or 2 halves), the same on every half.

    Args:
        impl: ``"kornia"`` (reference, clamps after every step) or ``"fused"`` (one affine colour map).
    Returns:
        ``(B, 3k, S, S)`` tensor on ``x``'s device.
    """
    if x.ndim != 4 or x.shape[1] % 3:
        raise OffroadError(f"augment input must be (B, 3k, S, S), got {tuple(x.shape)}")
    if impl not in IMPLS:
        raise OffroadError(f"augment impl must be one of {IMPLS}, got {impl!r}")
    b, c, h, w = x.shape
    if b == 0:
        return x
    p = {k: v.to(x.device) for k, v in params.items()}
    if impl == "fused" and not bool((p["hue"] != 0).any()):
        return _blur_selected(_fused(x, p), p)
    def per(t: torch.Tensor) -> torch.Tensor:
        return _per_half(t, c // 3, x.dtype)
    v = _flip_selected(x.reshape(b, c // 3, 3, h, w).clone(), p)  # (B, halves, 3, S, S): one 'clip' per sample
    f = v.reshape(-1, 3, h, w)  # (B * halves, 3, S, S)
    f = enhance.adjust_brightness_accumulative(f, per(p["brightness"]))
    f = enhance.adjust_contrast_with_mean_subtraction(f, per(p["contrast"]))
    f = enhance.adjust_saturation_with_gray_subtraction(f, per(p["saturation"]))
    if bool((p["hue"] != 0).any()):
        f = enhance.adjust_hue(f, per(p["hue"]) * 2.0 * torch.pi)
    f = torch.where(per(p["grey"].float())[:, None, None, None] > 0.5, rgb_to_grayscale(f).expand_as(f), f)
    return _blur_selected(f.clamp(0.0, 1.0).reshape(b, c, h, w), p)


def _blur_selected(x: torch.Tensor, p: dict[str, torch.Tensor]) -> torch.Tensor:
    """Gaussian blur (kornia) of the samples of ``x`` ``(B, 3k, S, S)`` whose ``p["blur"]`` sigma is at least
    0.05 px, every half and channel alike; the others are returned as they are."""
    sig = p.get("blur")  # absent from a parameter dict written before the blur existed
    if sig is None or not bool((sig >= 0.05).any()):
        return x
    sel = (sig >= 0.05).nonzero(as_tuple=True)[0]
    s = sig[sel].to(x.dtype)
    k = 2 * int(math.ceil(3.0 * float(s.max()))) + 1  # +-3 sigma of the widest
    out = x.clone()
    out[sel] = filters.gaussian_blur2d(x[sel], (k, k), torch.stack([s, s], 1))
    return out


def _fused(x: torch.Tensor, p: dict[str, torch.Tensor]) -> torch.Tensor:
    """Colour jitter + greyscale as one affine map per image, then the flips (they commute)."""
    b, c, h, w = x.shape
    k = c // 3
    def per(t: torch.Tensor) -> torch.Tensor:
        return _per_half(t, k, x.dtype)
    wgt = torch.tensor(GREY_WEIGHTS, dtype=x.dtype, device=x.device)  # (3,)
    v = x.reshape(b * k, 3, h * w)
    bc = per(p["brightness"]) * per(p["contrast"])  # (B k,)
    sat = torch.where(per(p["grey"].float()) > 0.5, torch.zeros_like(bc), per(p["saturation"]))
    eye = torch.eye(3, dtype=x.dtype, device=x.device)
    m = bc[:, None, None] * (sat[:, None, None] * eye + (1.0 - sat)[:, None, None] * wgt[None, None, :])  # (B k, 3, 3)
    mean_grey = v.mean(-1) @ wgt  # (B k,): mean of the grey image
    t = ((1.0 - per(p["contrast"])) * per(p["brightness"]) * mean_grey)[:, None, None]  # (B k, 1, 1)
    y = torch.baddbmm(t, m, v).clamp_(0.0, 1.0).reshape(b, k, 3, h, w)
    return _flip_selected(y, p).reshape(b, c, h, w)


def augment(x: torch.Tensor, cfg: AugmentConfig, generator: torch.Generator,
            impl: str = "kornia") -> tuple[torch.Tensor, dict]:
    """Draw and apply: returns the augmented ``(B, 3k, S, S)`` tensor and the params used."""
    params = draw_params(x.shape[0], cfg, generator)
    return apply_params(x, params, impl), params
