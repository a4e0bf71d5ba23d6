"""A residual patch encoder for small inputs: ResNet-18's layout with a CIFAR stem (``arch: resnet18``).

The AlexNet variants (:mod:`offroadlib.method.encoder`) open with an 11x11 filter; at the 32 px input of
the real profile that filter spans a third of the window. This variant is the layout that small-image
work uses instead: a 3x3 stem, four stages of two basic blocks (3x3, 3x3 with an identity or 1x1
shortcut), ``c, 2c, 4c, 8c`` channels with ``c = 64 * width``, strides 1, 2, 2, 2, then a global average
pool (texture statistics of the window, not its layout), one hidden fully connected layer
(``2048 * width``) and a linear projection to ``dim``. The stem strides by 2 from 64 px input on.

Cost per patch (forward multiply-accumulates, :meth:`~offroadlib.method.encoder.UnitEncoder.macs`), 6
channels, dim 64, at 32 px: width 0.25 36 M (0.8 M parameters), width 0.125 9.1 M (0.2 M); the real
recipe's ``alexnet_s2`` at width 0.5 is 23 M (5.6 M parameters).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from ..errors import OffroadError
from .encoder import UnitEncoder, _conv

__all__ = ["ResNetEncoder"]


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
    """ResNet-18-style encoder: ``(B, C, S, S)`` -> ``(B, D)`` unit-norm.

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
        super().__init__()
        if in_channels not in (3, 6) or dim < 1 or not width > 0 or input_size < 32:
            raise OffroadError(f"ResNetEncoder needs in_channels 3 or 6, dim >= 1, width > 0, input_size >= 32; "
                               f"got {in_channels}, {dim}, {width}, {input_size}")
        self.in_channels, self.dim, self.width, self.input_size, self.arch = in_channels, dim, width, input_size, \
            "resnet18"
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
