"""Self-supervised pretraining of the patch encoder on every frame of a drive (no labels).

The annotator marks about 10 % of a drive's frames; the other 90 % are free. Before the
anchor-supervised InfoNCE (:mod:`offroadlib.method.train`), the same encoder is pretrained on random
foreground + background samples of ALL given frames (SimCLR-style, in-batch negatives):

- ``batch_size`` centres are drawn uniformly over the frames, in rows ``[y_from * H, H)`` (the sky
  band at the top is mostly left out: anchors and segmentation live below it);
- the two views of one sample are an overlapping neighbour pair: the second centre is offset by up
  to ``shift * fg_size`` pixels in x and y, and each view gets its own augmentation draw
  (:mod:`offroadlib.method.augment`: flips, greyscale, brightness / contrast / saturation / hue; one draw
  shared by the view's two halves);
- loss: symmetric InfoNCE over the batch, ``logits = z1 @ z2.T / tau`` ``(B, B)``, the diagonal is
  the positive and the ``B - 1`` other samples are the negatives.

Windows come from frames resized once per window side (:class:`~offroadlib.method.patches.ScaledFrames`).
The returned state dict initialises :func:`offroadlib.method.train.train` (``init_state``).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from .augment import AugmentConfig, apply_params, draw_params
from ..errors import OffroadError
from ..data.manifest import Manifest
from .patches import ScaledFrames, to_image_tensor
from ..schedule import adam

__all__ = ["PretrainConfig", "pretrain_frames", "contrastive_pairs_loss", "pretrain"]


@dataclass
class PretrainConfig:
    """Settings of the self-supervised stage (``steps = 0`` turns it off).

    ``batch_size`` samples a step (``2 * batch_size`` encoded windows), Adam ``lr`` with a cosine
    decay, temperature ``tau``; ``shift`` is the largest centre offset of the second view as a share
    of the clip side; ``augment`` is the views' :class:`~offroadlib.method.augment.AugmentConfig` (no vertical flip,
    a little hue by default).
    """

    steps: int = 300
    batch_size: int = 64
    lr: float = 1e-3
    tau: float = 0.1
    shift: float = 0.5
    y_from: float = 0.3
    augment: AugmentConfig = field(default_factory=lambda: AugmentConfig(vflip=0.0, hue=0.05))
    max_frames: int = 400

    def __post_init__(self) -> None:
        if int(self.steps) < 0 or int(self.batch_size) < 2 or not self.lr > 0 or not self.tau > 1e-3:
            raise OffroadError(f"pretrain needs steps >= 0, batch_size >= 2, lr > 0, tau > 0.001; got "
                               f"{self.steps}, {self.batch_size}, {self.lr}, {self.tau}")
        if not (0 <= self.shift <= 2 and 0 <= self.y_from < 1 and int(self.max_frames) >= 1):
            raise OffroadError(f"pretrain needs 0 <= shift <= 2, 0 <= y_from < 1, max_frames >= 1; got "
                               f"{self.shift}, {self.y_from}, {self.max_frames}")
        if isinstance(self.augment, dict):
            self.augment = AugmentConfig.from_dict(self.augment)
        if not isinstance(self.augment, AugmentConfig):
            raise OffroadError(f"pretrain augment must be an AugmentConfig or a mapping, got {type(self.augment).__name__}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def pretrain_frames(manifests: Manifest | Sequence[Manifest], splits: Optional[Sequence[Optional[str]]] = ("train",),
                    max_frames: int = 400, seed: int = 0) -> list[tuple[Manifest, Any]]:
    """The frames pretraining may see: those of ``splits`` (labelled or not; ``None`` in ``splits``
    admits frames without a split). A manifest without any split contributes every frame. At most
    ``max_frames``, drawn evenly over the list (seeded)."""
    ms = [manifests] if isinstance(manifests, Manifest) else list(manifests)
    out = []
    for m in ms:
        has_split = any(f.split for f in m.frames)
        out += [(m, f) for f in m.frames if not has_split or splits is None or f.split in splits]
    if len(out) > max_frames:
        keep = np.sort(np.random.default_rng(seed).choice(len(out), max_frames, replace=False))
        out = [out[i] for i in keep]
    return out


def contrastive_pairs_loss(z1: torch.Tensor, z2: torch.Tensor, tau: float) -> torch.Tensor:
    """Symmetric in-batch InfoNCE of unit vectors ``z1, z2`` ``(B, D)`` (row i of each is one sample).

    Examples:
        >>> z = F.normalize(torch.eye(4), dim=1)
        >>> bool(contrastive_pairs_loss(z, z, 0.1) < 0.01)  # perfect pairs, orthogonal negatives
        True
        >>> round(float(contrastive_pairs_loss(torch.ones(3, 2) / 2 ** 0.5, torch.ones(3, 2) / 2 ** 0.5, 0.1)), 4)
        1.0986
    """
    logits = z1 @ z2.T / tau  # (B, B): diagonal = positives
    target = torch.arange(z1.shape[0], device=z1.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


def _draw(rng: np.random.Generator, shapes: np.ndarray, b: int, fg: float, cfg: PretrainConfig) -> tuple:
    """Frame index ``(B,)`` and the two views' centres ``(B, 2)`` each (source pixels)."""
    idx = rng.integers(0, len(shapes), b)
    h, w = shapes[idx, 0].astype(np.float64), shapes[idx, 1].astype(np.float64)
    x = rng.uniform(fg / 2, np.maximum(fg / 2 + 1, w - fg / 2))
    y = rng.uniform(np.minimum(cfg.y_from * h + fg / 2, h - fg / 2 - 1), h - fg / 2)
    c1 = np.stack([x, y], 1)
    c2 = c1 + rng.uniform(-cfg.shift, cfg.shift, (b, 2)) * fg
    c2[:, 0] = np.clip(c2[:, 0], 0, w - 1)
    c2[:, 1] = np.clip(c2[:, 1], 0, h - 1)
    return idx, c1.astype(np.float32), c2.astype(np.float32)


def pretrain(model: torch.nn.Module, frames: Sequence[tuple[Manifest, Any]], train_cfg, cfg: PretrainConfig,
             seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Pretrain ``model`` in place on ``frames`` (from :func:`pretrain_frames`).

    Args:
        model: an encoder (:class:`~offroadlib.method.encoder.UnitEncoder`; its device is used).
        train_cfg: the :class:`~offroadlib.config.TrainConfig` of the fine-tuning (``fg_size``, ``bg_scale``,
            ``input_size``, ``bf16``): the windows are composed exactly as there.
        cfg: :class:`PretrainConfig`.
    Returns:
        ``{"history": [loss per step], "seconds", "samples_per_s", "n_frames", "config"}``.
    Raises:
        OffroadError: no frames.
    """
    if not frames:
        raise OffroadError("pretraining needs at least one frame")
    dev = next(model.parameters()).device
    if cfg.steps == 0:
        return {"history": [], "seconds": 0.0, "samples_per_s": None, "n_frames": len(frames), "config": cfg.to_dict()}
    from tqdm import tqdm

    ims = [to_image_tensor(m.load_image(f), dev) for m, f in frames]  # one load per frame
    shapes = np.array([im.shape[1:] for im in ims])
    sides = [train_cfg.fg_size] + ([train_cfg.fg_size * train_cfg.bg_scale] if train_cfg.bg_scale else [])
    sf = ScaledFrames(ims, sides, train_cfg.input_size)
    del ims
    rng, gen = np.random.default_rng(seed + 7919), torch.Generator().manual_seed(seed + 7919)
    opt = adam(model.parameters(), lr=cfg.lr)
    acfg, b = cfg.augment, int(cfg.batch_size)
    hist = []
    model.train()
    t0 = time.perf_counter()
    for step in tqdm(range(cfg.steps), desc="pretrain", disable=not progress, leave=False, file=sys.stderr):
        for g in opt.param_groups:
            g["lr"] = cfg.lr * 0.5 * (1.0 + math.cos(math.pi * step / cfg.steps))
        idx, c1, c2 = _draw(rng, shapes, b, train_cfg.fg_size, cfg)
        bi = torch.from_numpy(np.concatenate([idx, idx])).to(dev)
        x = sf.compose(torch.from_numpy(np.concatenate([c1, c2])).to(dev), bi, train_cfg.fg_size, train_cfg.bg_scale)
        x = apply_params(x, draw_params(x.shape[0], acfg, gen), "fused")  # (2B, C, S, S), own draw per view
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=bool(getattr(train_cfg, "bf16", False))):
            z = model(x).float()
        loss = contrastive_pairs_loss(z[:b], z[b:], cfg.tau)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        hist.append(float(loss.detach()))
    secs = time.perf_counter() - t0
    model.eval()
    return {"history": hist, "seconds": secs, "samples_per_s": 2 * b * cfg.steps / secs if secs > 0 else None,
            "n_frames": len(frames), "config": cfg.to_dict(), "chance_loss": math.log(b)}
