"""Dense student encoder: a fully-convolutional net mapping an image region to an embedding map.

Why a separate, fully-convolutional student (issue 7, the paper's first open problem): the
teacher (:class:`~offroadlib.method.encoder.PatchEncoder`) fuses foreground and background early (6 input
channels, each a *resampled* window: the 32 px clip upsampled x2, the 128 px background
downsampled x0.5), so no layer after the first can be shared between overlapping windows, and its
fully connected layers see one window at a time. The student instead runs once over the region of
interest plus a context margin (the background half-size, 64 px) and produces a ``D``-dim map at
stride ``s`` (8 by default); a window's embedding is read from the map at the window's centre by
bilinear interpolation (:func:`sample_map`), then L2-normalised. Late fusion is built in: a fine
path (stride 8, receptive field about the 32 px clip) and a context path (stride 16, two dilated
3x3 convolutions, receptive field > 200 px, covering the 128 px background) are concatenated and
mixed by a 1x1 head. Its cost grows with the region's area, not with the number of windows.

Shape:
    input ``(B, 3, H, W)`` float in [0, 1], H and W multiples of 16 -> map ``(B, D, H / s, W / s)``
    (not normalised; :func:`sample_map` normalises after interpolation).

Map geometry: cell ``(i, j)`` of the map covers input pixels ``[j s, (j + 1) s)``, i.e.
``grid_sample(..., align_corners=False)`` on the map with the input's normalised coordinates.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..checks import check_config_keys, check_shape
from ..errors import OffroadError

__all__ = ["DenseConfig", "DenseStudent", "sample_map", "MULTIPLE"]

MULTIPLE = 16  # input sides must be multiples of this (total stride of the context path)


@dataclass
class DenseConfig:
    """Student architecture. ``widths``: channels at strides 2, 4, 8, 16; ``out_stride`` 4 or 8;
    ``margin``: context pixels around the region (>= the teacher's background half-size);
    ``fg_size``: the teacher's window side, which fixes where border windows are clamped."""

    dim: int = 128
    widths: tuple[int, int, int, int] = (16, 32, 64, 96)
    out_stride: int = 8
    margin: int = 64
    fg_size: float = 32.0

    def __post_init__(self) -> None:
        self.widths = tuple(int(w) for w in self.widths)
        if self.dim < 1 or len(self.widths) != 4 or min(self.widths) < 1 or self.out_stride not in (4, 8) \
                or self.margin < 0 \
                or not self.fg_size > 0:
            raise OffroadError(f"DenseConfig needs dim >= 1, 4 widths >= 1, out_stride 4 or 8, margin >= 0, fg_size > 0; "
                               f"got {self.dim}, {self.widths}, {self.out_stride}, {self.margin}, {self.fg_size}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["widths"] = list(self.widths)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DenseConfig":
        check_config_keys(cls, d, "dense")
        return cls(**d)


def _cbr(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride, dilation, dilation=dilation, bias=False), nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True)]


class DenseStudent(nn.Module):
    """Fully-convolutional embedding net ``(B, 3, H, W)`` -> ``(B, D, H / s, W / s)``.

    Examples:
        >>> _ = torch.manual_seed(0)
        >>> m = DenseStudent(DenseConfig(dim=8, widths=(8, 8, 16, 16))).eval()
        >>> tuple(m(torch.rand(1, 3, 64, 96)).shape)
        (1, 8, 8, 12)
    """

    def __init__(self, cfg: DenseConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or DenseConfig()
        c1, c2, c3, c4 = cfg.widths
        self.register_buffer("mean", torch.tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1), persistent=False)
        self.s4 = nn.Sequential(*_cbr(3, c1, 2), *_cbr(c1, c2, 2), *_cbr(c2, c2))            # stride 4
        self.s8 = nn.Sequential(*_cbr(c2, c3, 2), *_cbr(c3, c3))                             # stride 8
        self.s16 = nn.Sequential(*_cbr(c3, c4, 2), *_cbr(c4, c4, dilation=2), *_cbr(c4, c4, dilation=2))
        cin = c3 + c4 + (c2 if cfg.out_stride == 4 else 0)
        self.head = nn.Sequential(nn.Conv2d(cin, cfg.dim, 1, bias=False), nn.BatchNorm2d(cfg.dim),
                                  nn.ReLU(inplace=True), nn.Conv2d(cfg.dim, cfg.dim, 1))
        self.dim = cfg.dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        check_shape(x, ("B", 3, "H", "W"), "DenseStudent input")
        if x.shape[2] % MULTIPLE or x.shape[3] % MULTIPLE:
            raise OffroadError(f"DenseStudent input sides must be multiples of {MULTIPLE}, got {tuple(x.shape[2:])}")
        f4 = self.s4(x - self.mean.to(x.dtype))
        f8 = self.s8(f4)
        f16 = self.s16(f8)
        ref = f4 if self.cfg.out_stride == 4 else f8
        parts = [f8, f16] if self.cfg.out_stride == 8 else [f4, f8, f16]
        parts = [p if p.shape[2:] == ref.shape[2:] else
                 F.interpolate(p, size=ref.shape[2:], mode="bilinear", align_corners=False) for p in parts]
        return self.head(torch.cat(parts, dim=1))


def sample_map(fmap: torch.Tensor, uv: torch.Tensor, in_hw: tuple[int, int], raw: bool = False) -> torch.Tensor:
    """Bilinearly read a map at input-pixel positions and L2-normalise.

    Args:
        fmap: ``(B, D, h, w)`` map of inputs of size ``in_hw = (H, W)``.
        uv: ``(B, N, 2)`` ``[u, v]`` positions in input pixels (pixel-centre convention), or
            ``(B, gh, gw, 2)`` for a grid of positions.
        raw: return the interpolated map ``(B, D, gh, gw)`` (or ``(B, D, N, 1)``), not normalised.
    Returns:
        ``(B, N, D)`` (or ``(B, gh, gw, D)``) float32 unit vectors.
    """
    check_shape(fmap, ("B", "D", "h", "w"), "fmap")
    grid = uv if uv.ndim == 4 else uv[:, :, None, :]
    h, w = in_hw
    g = torch.stack([(2 * grid[..., 0] + 1) / w - 1, (2 * grid[..., 1] + 1) / h - 1], dim=-1).to(fmap.dtype)
    z = F.grid_sample(fmap, g, mode="bilinear", padding_mode="border", align_corners=False)  # (B, D, gh, gw)
    if raw:
        return z
    z = F.normalize(z.float(), dim=1).permute(0, 2, 3, 1)
    return z if uv.ndim == 4 else z[:, :, 0, :]
