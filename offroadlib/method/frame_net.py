"""A whole-frame network beside the window encoder: one pass a frame, a feature at every anchor or pixel.

Why: a window (the clip and its background) never sees where in the scene it lies, nor the surface around it
beyond its background. On YCOR's validation groups, even the window encoder trained on dense class masks stayed
near 0.52 anchor ARI, where this network, trained on the same masks, reached 0.66 (``docs/experiments``,
seventeenth session). Trained on the clicks alone and joined to the window's embedding, it passed the recipe rule
on fresh seeds (+0.041 [+0.012, +0.069] validation ARI).

:class:`FrameNet`: the frame resized to ``work_width`` px; four stride-2 stages of two 3x3 convolutions with
BatchNorm and ReLU (32, 64, 128, 128 channels; the fourth stage's last two dilated 2 and 4), a feature pyramid back
to stride 4 (64 channels: lateral 1x1 convolutions, nearest upsampling) and a 3x3 + 1x1 head to ``dim``.
0.79 M parameters at ``dim`` 32; :meth:`FrameNet.macs` counts a frame's multiply-accumulates. With ``backbone: lite0``
the four stages are EfficientNet-Lite0's (:mod:`.lite0`, strides 4-32, from ImageNet weights) under the same pyramid
and head (``lite1``, ``lite2``: its larger siblings, the same way).

A point's feature is the map read bilinearly there, unit length (:func:`sample_points`). The :func:`pair` is the
window's and the frame's unit embeddings side by side / sqrt(2): unit length, its cosine the mean of the two.
:class:`FrameEmbed` embeds points of one image (map cached per image); :mod:`.frame_train` trains the network on the
anchors.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Optional, Sequence

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ..config import FrameConfig
from ..errors import OffroadError
from .lite0 import VARIANTS, Lite0
from .patches import image_key, to_image_tensor

__all__ = ["FrameNet", "frame_input", "sample_points", "FrameEmbed", "frame_of", "frame_embed", "frame_only",
           "fast_path_ready", "with_frame", "pair", "scale_parts"]

MEAN, STD = 0.45, 0.25  # input standardisation (the frames' grey level, roughly)


def _block(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


class FrameNet(nn.Module):
    """``(B, 3, H, W)`` in [0, 1] -> ``(B, dim, ceil(H / 4), ceil(W / 4))`` feature map (not normalised).

    Examples:
        >>> _ = torch.manual_seed(0)
        >>> net = FrameNet(FrameConfig(dim=8)).eval()
        >>> tuple(net(torch.rand(1, 3, 64, 96)).shape)
        (1, 8, 16, 24)
    """

    def __init__(self, cfg: Optional[FrameConfig] = None) -> None:
        super().__init__()
        self.cfg = cfg or FrameConfig()
        self.dim = int(self.cfg.dim)
        if self.cfg.backbone in VARIANTS:  # ImageNet's layers (loaded by the training, kept in the model's weights)
            self.lite = Lite0(classifier=False, variant=self.cfg.backbone)
            self.lite.freeze(int(self.cfg.freeze))  # its leading stages stay at the loaded weights
            chans: tuple[int, ...] = VARIANTS[self.cfg.backbone].channels
        else:
            self.s1 = nn.Sequential(_block(3, 32, 2), _block(32, 32))
            self.s2 = nn.Sequential(_block(32, 64, 2), _block(64, 64))
            self.s3 = nn.Sequential(_block(64, 128, 2), _block(128, 128))
            self.s4 = nn.Sequential(_block(128, 128, 2), _block(128, 128, 1, 2), _block(128, 128, 1, 4))
            chans = (64, 128, 128)
        self.lat = nn.ModuleList([nn.Conv2d(c, 64, 1) for c in chans])
        self.head = nn.Sequential(_block(64, 64), nn.Conv2d(64, self.dim, 1))

    def pyramid(self, x: torch.Tensor) -> list[torch.Tensor]:
        """The backbone's maps, finest (stride 4) first."""
        if hasattr(self, "lite"):
            return self.lite.features(x)
        x2 = self.s2(self.s1((x - MEAN) / STD))
        x3 = self.s3(x2)
        return [x2, x3, self.s4(x3)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != 3:
            raise OffroadError(f"FrameNet expects (B, 3, H, W), got {tuple(x.shape)}")
        maps = self.pyramid(x)
        p = self.lat[-1](maps[-1])
        for lat, m in zip(self.lat[-2::-1], maps[-2::-1]):  # top-down: lateral + the coarser sum upsampled
            p = lat(m) + F.interpolate(p, size=m.shape[-2:], mode="nearest")
        return self.head(p)

    def train(self, mode: bool = True) -> "FrameNet":
        """As ``nn.Module.train``; the ImageNet backbone's BatchNorm statistics stay as loaded (a few frames a
        batch would overwrite what 1.28 M images estimated)."""
        super().train(mode)
        if hasattr(self, "lite"):
            for m in self.lite.modules():
                if isinstance(m, nn.BatchNorm2d):
                    m.eval()
        return self

    def macs(self, height: int, width: int) -> int:
        """Forward multiply-accumulates of one ``height x width`` input (convolutions), by tracing it."""
        total = 0

        def hook(mod: nn.Module, inp: tuple, out: torch.Tensor) -> None:
            nonlocal total
            total += out[0].numel() * mod.in_channels * mod.kernel_size[0] * mod.kernel_size[1] // mod.groups

        hs, was = [m.register_forward_hook(hook) for m in self.modules() if isinstance(m, nn.Conv2d)], self.training
        with torch.no_grad():
            self.eval()(torch.zeros(1, 3, int(height), int(width), device=next(self.parameters()).device))
        self.train(was)
        for h in hs:
            h.remove()
        return total


def frame_input(image: np.ndarray, work_width: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """``(H, W, 3)`` uint8 -> ``(1, 3, h, work_width)`` float in [0, 1] (:func:`~.patches.to_image_tensor`), resized
    with antialiasing (h keeps the aspect: ``round(H * work_width / W)``)."""
    t = to_image_tensor(image, device)[None]
    h = max(8, round(t.shape[2] * work_width / t.shape[3]))
    return F.interpolate(t, size=(h, int(work_width)), mode="bilinear", antialias=True, align_corners=False)


def sample_points(fmap: torch.Tensor, pts: torch.Tensor, size: Sequence[int]) -> torch.Tensor:
    """Read ``fmap (1, D, h, w)`` bilinearly at ``pts (N, 2)`` ``[x, y]`` (pixels of the ``size = (H, W)`` input
    it was computed from): ``(N, D)`` unit vectors."""
    g = torch.stack([pts[:, 0] / size[1], pts[:, 1] / size[0]], 1) * 2 - 1
    z = F.grid_sample(fmap, g.view(1, 1, -1, 2).to(fmap.dtype), mode="bilinear", align_corners=False)
    return F.normalize(z[0, :, 0].T.float(), dim=1)


class FrameEmbed:
    """:data:`~offroadlib.method.embed.EmbedFn` of a :class:`FrameNet`: ``(image (H, W, 3), centers (N, 2)) ->
    (N, D)`` unit vectors, one pass of the network per image (its map is kept for the next call on the same
    image, as :func:`~offroadlib.inference.segment.segment_exact` calls in batches)."""

    def __init__(self, net: FrameNet) -> None:
        self.net = net.eval()
        self._key: Any = None
        self._map: Any = None

    @torch.no_grad()
    def image_map(self, image: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, tuple[int, int], float]:
        """``(map (1, D, h/4, w/4), input size (h, w), scale input px / image px)`` of one image (``(H, W, 3)``
        uint8, or a ``(3, H, W)`` tensor, uint8 or float in [0, 1], read as uint8)."""
        image = _as_uint8(image) if isinstance(image, torch.Tensor) else np.asarray(image)
        key = image_key(image)
        if self._key != key:
            x = frame_input(image, self.net.cfg.work_width, next(self.net.parameters()).device)
            self._key, self._map = key, (self.net.eval()(x).float(), tuple(x.shape[-2:]),
                                         self.net.cfg.work_width / image.shape[1])
        return self._map

    @torch.no_grad()
    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        fmap, size, s = self.image_map(image)
        pts = torch.as_tensor(np.asarray(centers, np.float32).reshape(-1, 2) * s, device=fmap.device)
        return sample_points(fmap, pts, size).cpu().numpy()


def _as_uint8(image: torch.Tensor) -> np.ndarray:
    """A ``(3, H, W)`` tensor (uint8, or float in [0, 1]) as an ``(H, W, 3)`` uint8 array."""
    t = image.detach().cpu()
    if t.dtype != torch.uint8:
        t = (t.float().clamp(0, 1) * 255).round().to(torch.uint8)
    return t.permute(1, 2, 0).contiguous().numpy()


def frame_of(model: Any) -> Optional[FrameNet]:
    """The frame network a window model carries (``model.frame_net``), or None."""
    net = getattr(model, "frame_net", None) if isinstance(model, nn.Module) else None
    return net if isinstance(net, FrameNet) else None


def frame_embed(frame: Any) -> Optional[FrameEmbed]:
    """The :class:`FrameEmbed` of ``frame``: a window model (its ``frame_net``), a :class:`FrameNet`, or a
    ``FrameEmbed`` (returned as it is, with its cache); None for None or a model without one."""
    if frame is None or isinstance(frame, FrameEmbed):
        return frame
    net = frame if isinstance(frame, FrameNet) else frame_of(frame)
    return FrameEmbed(net) if net is not None else None


def frame_only(model: Any) -> bool:
    """True when ``model``'s embedding is its frame network's alone (a ``frame_net`` of ``cfg.weight`` 1): the window
    part of its pair is then zero, so the windows need no training, no embedding and no distilled student."""
    net = model if isinstance(model, FrameNet) else frame_of(model)
    return net is not None and float(net.cfg.weight) == 1.0


def fast_path_ready(student: Any, model: Any) -> bool:
    """True when the fast (dense) path can segment with ``model``: it has a distilled ``student``, or its frame
    network alone is its embedding (:func:`frame_only`), whose map the path reads at every window without one."""
    return student is not None or frame_only(model)


def with_frame(frame: Optional[FrameEmbed], window: Callable[[], np.ndarray], image, centers: np.ndarray,
               dim: int) -> np.ndarray:
    """The embedding of an embed function whose model may carry a frame network: ``window() (N, D1 = dim)`` as it
    is when ``frame`` is None, else its :func:`pair` with ``frame(image, centers)`` at the network's ``cfg.weight``;
    at weight 1 ``window`` is not called (its part of the pair is zero whatever it holds)."""
    if frame is None:
        return window()
    w = float(frame.net.cfg.weight)
    win = np.zeros((len(np.asarray(centers).reshape(-1, 2)), int(dim)), np.float32) if w == 1.0 else window()
    return pair(win, frame(image, centers), w)


def scale_parts(window, frame, weight: float = 0.5):
    """The pair's two unit parts (arrays or tensors; or their cosines with a centre's parts) scaled so that their
    cosine is ``(1 - weight)`` times the window's plus ``weight`` times the frame's: ``sqrt(1 - weight)`` and
    ``sqrt(weight)``, both divided by sqrt(2) at 0.5 (bit for bit the pair as it has always been formed)."""
    w = float(weight)
    if w == 0.5:
        return window / math.sqrt(2.0), frame / math.sqrt(2.0)
    return window * math.sqrt(1 - w), frame * math.sqrt(w)


def pair(window: np.ndarray, frame: np.ndarray, weight: float = 0.5) -> np.ndarray:
    """Two embeddings of the same points side by side: ``(N, D1)``, ``(N, D2)`` -> ``(N, D1 + D2)`` unit length
    (each part normalised, then scaled by :func:`scale_parts`): its cosine is ``(1 - weight)`` times the window's
    plus ``weight`` times the frame's (the mean at 0.5; the frame's alone at 1, the window part then zero).

    Examples:
        >>> z = pair(np.array([[3.0, 4.0]]), np.array([[0.0, 2.0]]))
        >>> [round(float(v), 4) for v in z[0]], round(float(np.linalg.norm(z)), 4)
        ([0.4243, 0.5657, 0.0, 0.7071], 1.0)
        >>> [float(v) for v in pair(np.array([[3.0, 4.0]]), np.array([[0.0, 2.0]]), 1.0)[0]]
        [0.0, 0.0, 0.0, 1.0]
    """
    a = window / np.maximum(np.linalg.norm(window, axis=1, keepdims=True), 1e-12)
    b = frame / np.maximum(np.linalg.norm(frame, axis=1, keepdims=True), 1e-12)
    return np.concatenate(scale_parts(a, b, weight), 1).astype(np.float32)
