"""Patch encoder f_theta: an AlexNet-style CNN with BatchNorm and an L2-normalised output (paper III-B4).

The layout follows AlexNet as the authors' code uses it (CMC's half-width AlexNet with BatchNorm):
five conv layers (11x11/4, 5x5, 3x3, 3x3, 3x3; 96, 256, 384, 384, 256 channels at ``width=1``) with
max-pooling after conv 1, 2 and 5, then two hidden fully connected layers (4096 at ``width=1``) and a
linear projection to ``dim``. ``width`` scales every layer (0.5 = the authors' half AlexNet). The first
layer takes 6 channels (foreground + background) or 3. The conv stack runs at any input size >= 32 (below 64 the last pool is dropped);
the flattened size is computed at construction for the given ``input_size`` (64 on CPU, 224 as in the
paper's code).

Cost per patch (multiply-accumulates, forward), from :meth:`PatchEncoder.macs`: at ``input_size=64``,
6 channels, width 0.5, dim 128: 27 M (5.7 M parameters); width 0.25: 8.8 M (1.5 M parameters);
at 224, width 0.5: 362 M (14.9 M parameters). Training costs about 3x the forward per patch.

``ResNetEncoder`` (``arch: resnet18``) is the layout small-image work uses instead of AlexNet's 11x11 opening
filter (at 32 px input that filter spans a third of the window): a 3x3 stem (stride 2 from 64 px input on), four
stages of two basic blocks (3x3, 3x3, identity or 1x1 shortcut; ``c, 2c, 4c, 8c`` channels, ``c = 64 * width``;
strides 1, 2, 2, 2), a global average pool (texture statistics of the window, not its layout), one hidden layer
(``2048 * width``) and the projection. At 32 px, 6 channels, dim 64: width 0.25 36 M MACs (0.8 M parameters),
width 0.125 9.1 M (0.2 M); ``alexnet_s2`` at width 0.5 23 M (5.6 M).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import EncoderConfig
from ..errors import OffroadError

__all__ = ["UnitEncoder", "PatchEncoder", "ResNetEncoder", "build_model", "ARCHS"]

# conv1 stride per architecture: "alexnet" is the paper's (11x11 / 4; at 32 px input conv3-conv5 run
# on 1x1 maps, at 64 px on 3x3); "alexnet_s2" strides conv1 by 2 so that at 32 px input conv3-conv5
# run on 3x3 maps (the map sizes of the paper's AlexNet at 64 px, a quarter of the pixels to crop)
ARCHS = {"alexnet": 4, "alexnet_s2": 2}  # config.ENCODER_ARCHS adds "resnet18" (ResNetEncoder below)


def _conv(cin: int, cout: int, k: int, s: int, p: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, k, s, p, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class UnitEncoder(nn.Module):
    """What every encoder shares: ``conv`` (a map stack), ``fc`` (to ``feature_dim``), ``head`` (to ``dim``).

    ``(B, C, S, S)`` -> ``(B, D)`` unit-norm. This constructor checks and stores the arguments every encoder takes;
    subclasses then build ``conv``, ``fc``, ``head`` and set ``feature_dim``.
    """

    feature_dim: int

    def __init__(self, in_channels: int, dim: int, width: float, input_size: int, arch: str) -> None:
        super().__init__()
        if in_channels not in (3, 6) or dim < 1 or not width > 0 or input_size < 32:
            raise OffroadError(f"{type(self).__name__} needs in_channels 3 or 6, dim >= 1, width > 0, "
                               f"input_size >= 32; got {in_channels}, {dim}, {width}, {input_size}")
        self.in_channels, self.dim, self.width, self.input_size, self.arch = in_channels, dim, width, input_size, arch

    @property
    def embed_dim(self) -> int:
        """Dimension of the embedding a window gets: ``dim``, plus the frame network's (:mod:`.frame_net`)."""
        net = getattr(self, "frame_net", None)
        return self.dim + (int(net.dim) if net is not None else 0)

    def _check(self, x: torch.Tensor) -> None:
        if x.ndim != 4 or x.shape[1] != self.in_channels or x.shape[2:] != (self.input_size, self.input_size):
            raise OffroadError(f"{type(self).__name__} expects (B, {self.in_channels}, {self.input_size}, "
                               f"{self.input_size}), got {tuple(x.shape)}")

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The feature before the projection ``(B, F)`` (F = ``feature_dim``), for analysis."""
        self._check(x)
        return self.fc(self.conv(x).flatten(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, C, S, S)`` -> L2-normalised ``(B, D)``."""
        return F.normalize(self.head(self.features(x)), dim=1)

    def macs(self) -> int:
        """Forward multiply-accumulates per patch (conv and linear layers), by tracing one input."""
        total = 0
        def hook(mod: nn.Module, inp: tuple, out: torch.Tensor) -> None:
            nonlocal total
            if isinstance(mod, nn.Conv2d):
                total += out[0].numel() * mod.in_channels * mod.kernel_size[0] * mod.kernel_size[1] // mod.groups
            elif isinstance(mod, nn.Linear):
                total += mod.in_features * mod.out_features
        hs = [m.register_forward_hook(hook) for m in self.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
        was = self.training
        self.eval()
        with torch.no_grad():
            self(torch.zeros(1, self.in_channels, self.input_size, self.input_size))
        self.train(was)
        for h in hs:
            h.remove()
        return total


class PatchEncoder(UnitEncoder):
    """AlexNet-style encoder: ``(B, C, S, S)`` -> ``(B, D)`` unit-norm.

    Args:
        in_channels: 6 (foreground + background) or 3.
        dim: output dimension D.
        width: channel multiplier (0.5 = half AlexNet).
        input_size: S the model is built for (>= 32; 64 CPU default, 224 paper).
        arch: ``"alexnet"`` (the paper's, the reference) or ``"alexnet_s2"`` (conv1 stride 2, see ``ARCHS``).
    Raises:
        OffroadError: bad arguments.

    Examples:
        >>> _ = torch.manual_seed(0)
        >>> m = PatchEncoder(6, 8, width=0.25).eval()
        >>> z = m(torch.rand(2, 6, 64, 64))
        >>> tuple(z.shape), bool(torch.allclose(z.norm(dim=1), torch.ones(2)))
        ((2, 8), True)
    """

    def __init__(self, in_channels: int = 6, dim: int = 128, width: float = 0.5, input_size: int = 64,
                 arch: str = "alexnet") -> None:
        if arch not in ARCHS:
            raise OffroadError(f"PatchEncoder arch must be one of {sorted(ARCHS)}, got {arch!r}")
        super().__init__(in_channels, dim, width, input_size, arch)
        c = [max(8, int(round(n * width))) for n in (96, 256, 384, 384, 256)]
        hidden = max(16, int(round(4096 * width)))
        layers = [*_conv(in_channels, c[0], 11, ARCHS[arch], 2), nn.MaxPool2d(3, 2, ceil_mode=True),
                  *_conv(c[0], c[1], 5, 1, 2), nn.MaxPool2d(3, 2, ceil_mode=True),
                  *_conv(c[1], c[2], 3, 1, 1), *_conv(c[2], c[3], 3, 1, 1), *_conv(c[3], c[4], 3, 1, 1)]
        with torch.no_grad():
            n = nn.Sequential(*layers).eval()(torch.zeros(1, in_channels, input_size, input_size)).shape[-1]
        if n >= 3:  # the last pool needs a 3x3 map (absent below 64 px input)
            layers.append(nn.MaxPool2d(3, 2, ceil_mode=True))
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():  # eval: the probe must not touch BatchNorm's running statistics
            flat = self.conv.eval()(torch.zeros(1, in_channels, input_size, input_size)).numel()
        self.conv.train()
        self.fc = nn.Sequential(
            nn.Linear(flat, hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(inplace=True),
            nn.Linear(hidden, hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(inplace=True),
        )
        self.head = nn.Linear(hidden, dim)
        self.feature_dim = hidden


class _Block(nn.Module):
    """Basic block: ``(B, cin, H, W)`` -> ``(B, cout, H / s, W / s)``."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.body = nn.Sequential(*_conv(cin, cout, 3, stride, 1), nn.Conv2d(cout, cout, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(cout))
        self.short = (nn.Identity() if stride == 1 and cin == cout else
                      nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.short(x))


class ResNetEncoder(UnitEncoder):
    """ResNet-18-style encoder (``arch: resnet18``): ``(B, C, S, S)`` -> ``(B, D)`` unit-norm.

    Args:
        in_channels: 6 (foreground + background) or 3.
        dim: output dimension D.
        width: channel multiplier (first stage ``64 * width`` channels).
        input_size: S the model is built for (>= 32).
    Raises:
        OffroadError: bad arguments.

    Examples:
        >>> _ = torch.manual_seed(0)
        >>> m = ResNetEncoder(6, 8, width=0.125, input_size=32).eval()
        >>> z = m(torch.rand(2, 6, 32, 32))
        >>> tuple(z.shape), bool(torch.allclose(z.norm(dim=1), torch.ones(2)))
        ((2, 8), True)
    """

    def __init__(self, in_channels: int = 6, dim: int = 64, width: float = 0.25, input_size: int = 32) -> None:
        super().__init__(in_channels, dim, width, input_size, "resnet18")
        c = [max(8, int(round(64 * width))) * m for m in (1, 2, 4, 8)]
        hidden = max(16, int(round(2048 * width)))
        layers = _conv(in_channels, c[0], 3, 1 if input_size < 64 else 2, 1)
        cin = c[0]
        for cout, stride in zip(c, (1, 2, 2, 2)):
            layers += [_Block(cin, cout, stride), _Block(cout, cout, 1)]
            cin = cout
        self.conv = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1))
        self.fc = nn.Sequential(nn.Linear(c[3], hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(inplace=True))
        self.head = nn.Linear(hidden, dim)
        self.feature_dim = hidden


def build_model(cfg: EncoderConfig) -> UnitEncoder:
    """The untrained encoder of ``cfg`` (any :class:`~offroadlib.config.EncoderConfig`, e.g. a ``TrainConfig``):
    :class:`PatchEncoder` for the AlexNet archs, :class:`ResNetEncoder` for ``resnet18``; with ``cfg.frame``, a
    :class:`~offroadlib.method.frame_net.FrameNet` as its ``frame_net`` (built after the window layers, so
    their initialisation is the same with it or without)."""
    arch = getattr(cfg, "arch", "alexnet")
    if arch == "resnet18":
        model: UnitEncoder = ResNetEncoder(cfg.in_channels, cfg.dim, cfg.width, cfg.input_size)
    else:
        model = PatchEncoder(cfg.in_channels, cfg.dim, cfg.width, cfg.input_size, arch)
    if getattr(cfg, "frame", None) is not None:
        from .frame_net import FrameNet

        model.frame_net = FrameNet(cfg.frame)
    return model
