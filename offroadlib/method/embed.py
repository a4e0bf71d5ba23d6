"""Encoding windows with a trained encoder: the windows of one image (:func:`embed_boxes`, the
:data:`EmbedFn` of an encoder), the anchors of annotated frames (:class:`AnchorSet`,
:func:`embed_anchors`) and K-means centres on the training anchors (:func:`train_centres`).
Scoring them is :mod:`offroadlib.evaluation.evaluate`'s."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from ..checks import check_shape
from ..data.manifest import Manifest
from ..data.records import Frame
from ..data.splits import frames_of
from ..errors import OffroadError, fail
from .patches import compose, to_image_tensor

__all__ = ["EmbedFn", "embed_views", "embed_boxes", "EncoderEmbed", "encoder_embed_fn", "AnchorSet", "embed_anchors", "train_centres"]

EmbedFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``embed_fn(image (H, W, 3) uint8, centers (N, 2) float [x, y]) -> (N, D) float32``."""


def embed_views(embed_one: Callable[[float], np.ndarray], scales: Sequence[float]) -> np.ndarray:
    """Windows embedded at several clip sizes: ``embed_one(fg_size_scale) -> (N, D)`` unit vectors per view,
    combined as the renormalised mean (one view: returned as it is, bit for bit).

    Examples:
        >>> z = embed_views(lambda s: np.array([[1.0, 0.0]]) if s == 1 else np.array([[0.0, 1.0]]), (1.0, 2.0))
        >>> [round(float(v), 4) for v in z[0]]
        [0.7071, 0.7071]
    """
    scales = tuple(scales)
    if len(scales) == 1 and scales[0] == 1.0:
        return embed_one(1.0)
    z = sum(embed_one(float(s)).astype(np.float64) for s in scales)
    return (z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)).astype(np.float32)


@torch.no_grad()
def embed_boxes(model: torch.nn.Module, image: np.ndarray | torch.Tensor, centers: np.ndarray | torch.Tensor,
                cfg, batch: int = 4096) -> np.ndarray:
    """Encode windows centred at ``centers`` of one image: ``(N, D)`` float32 unit vectors.

    Args:
        model: an encoder (:class:`~offroadlib.method.encoder.UnitEncoder`; put in eval mode here; runs on its device).
        image: ``(H, W, 3)`` uint8 or a ``(3, H, W)`` tensor (uint8, or float in [0, 1]).
        centers: ``(N, 2)`` ``[x, y]`` pixels.
        cfg: a :class:`~offroadlib.config.TrainConfig` (``fg_size``, ``bg_scale``, ``input_size``, and
            ``view_scales``: one view per scale, :func:`embed_views`).
        batch: windows per forward pass.
    """
    if batch < 1:
        raise OffroadError(f"batch must be >= 1, got {batch}")
    dev = next(model.parameters()).device
    img = to_image_tensor(image, dev)
    c = torch.as_tensor(np.asarray(centers, dtype=np.float32) if not isinstance(centers, torch.Tensor) else centers)
    check_shape(c, ("N", 2), "centers")
    c = c.to(dev, torch.float32)
    model.eval()

    def one(scale: float) -> np.ndarray:
        out = np.empty((c.shape[0], model.dim), np.float32)
        for s in range(0, c.shape[0], batch):  # batches of windows, not single windows
            cc = c[s:s + batch]
            x = compose(img[None], cc, torch.zeros(cc.shape[0], dtype=torch.long, device=dev), cfg.fg_size * scale,
                        cfg.bg_scale, cfg.input_size)
            out[s:s + batch] = model(x).float().cpu().numpy()
        return out

    return embed_views(one, cfg.view_scales)


class EncoderEmbed:
    """:data:`EmbedFn` of a trained (or random) encoder: ``(image (H, W, 3), centers (N, 2)) -> (N, D)``; for an
    encoder with a frame network (:mod:`offroadlib.method.frame_net`) the pair of both, ``D = model.embed_dim``."""

    def __init__(self, model, cfg, batch: int = 4096) -> None:
        from .frame_net import frame_embed

        self.model, self.cfg, self.batch = model, cfg, int(batch)
        self.fg_size = int(round(cfg.fg_size))
        self.frame = frame_embed(model)

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        from .frame_net import with_frame

        win = lambda: embed_boxes(self.model, image, centers, self.cfg, self.batch)  # noqa: E731
        return with_frame(self.frame, win, image, centers, self.model.dim)


def encoder_embed_fn(model, cfg, batch: int = 4096) -> EncoderEmbed:
    """Wrap an encoder (:class:`~offroadlib.method.encoder.UnitEncoder`) and its ``TrainConfig`` as an :data:`EmbedFn`.

    Examples:
        >>> from offroadlib.evaluation.baselines import random_encoder
        >>> from offroadlib.config import TrainConfig
        >>> cfg = TrainConfig(fg_size=8, input_size=32, width=0.25, dim=8)
        >>> fn = encoder_embed_fn(random_encoder(cfg, seed=0), cfg)
        >>> z = fn(np.zeros((40, 40, 3), np.uint8), np.array([[10.0, 10.0], [30.0, 20.0]]))
        >>> z.shape, fn.fg_size
        ((2, 8), 8)
    """
    return EncoderEmbed(model, cfg, batch)


@dataclass
class AnchorSet:
    """Embedded anchors. ``features (N, D)`` float32, ``labels (N,)`` int64 (per-frame ids),
    ``frame_ids (N,)`` str, ``frame_index (N,)`` int (running index over ``frames``), ``centers (N, 2)``,
    ``manifest_index (N,)`` int into ``manifests``; ``frames`` are the frames used, in index order."""

    features: np.ndarray
    labels: np.ndarray
    frame_ids: np.ndarray
    frame_index: np.ndarray
    centers: np.ndarray
    manifest_index: np.ndarray
    manifests: list[Manifest] = field(default_factory=list)
    frames: list[Frame] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.labels.shape[0])


def _as_list(manifests: Manifest | Sequence[Manifest]) -> list[Manifest]:
    return [manifests] if isinstance(manifests, Manifest) else list(manifests)


def embed_anchors(embed_fn: EmbedFn, manifests: Manifest | Sequence[Manifest], split: Optional[str] = "train",
                  frames: Optional[Sequence[Frame]] = None, drive: Optional[str] = None) -> AnchorSet:
    """Embed every anchor (at its box centre) of the annotated frames of ``split`` (None: all), only
    those of ``drive`` (``same_drive`` / ``new_drive``, :mod:`offroadlib.data.splits`) when given, or of
    ``frames`` (one manifest), one embed call per frame.

    Raises:
        OffroadError: no annotated frame to embed.
    """
    from ..method.patches import box_centers

    ms = _as_list(manifests)
    feats, labs, fids, fidx, cens, midx, used = [], [], [], [], [], [], []
    for mi, m in enumerate(ms):
        chosen = [f for f in frames if f.anchors] if frames is not None else frames_of(m, split, drive, annotated=True)
        for f in chosen:  # one pass per frame; the frame's anchors in one batch
            c = box_centers(f.anchor_boxes())
            feats.append(np.asarray(embed_fn(m.load_image(f), c), np.float32))
            labs.append(f.anchor_labels())
            fids.append(np.full(len(c), f.id, dtype=object))
            fidx.append(np.full(len(c), len(used)))
            cens.append(c)
            midx.append(np.full(len(c), mi))
            used.append(f)
    if not feats:
        raise fail(f"no annotated frames with split '{split}'{f' ({drive})' if drive else ''} in "
                   f"{[str(m.path) for m in ms]}")
    return AnchorSet(np.concatenate(feats), np.concatenate(labs), np.concatenate(fids).astype(str),
                     np.concatenate(fidx), np.concatenate(cens), np.concatenate(midx), ms, used)


def train_centres(embed_fn: EmbedFn, manifests: Manifest | Sequence[Manifest], k: int = 6, seed: int = 0,
                  n_init: int = 10, split: Optional[str] = "train") -> tuple[np.ndarray, AnchorSet]:
    """K-means centres ``(K, D)`` on the anchors of the ``split`` frames; returns them and the anchors.

    An embed function with a ``fit(images, centers)`` method (the hand-made features) is fitted on
    the same training anchors first, so its standardisation never sees evaluation data.
    """
    from ..method.cluster import fit_centres
    from ..method.patches import box_centers

    if hasattr(embed_fn, "fit"):
        frames = [(m, f) for m in _as_list(manifests) for f in m.frames_with_anchors(split)]
        if not frames:
            raise fail(f"no annotated frames with split '{split}'", _as_list(manifests)[0].path)
        embed_fn.fit([m.load_image(f) for m, f in frames], [box_centers(f.anchor_boxes()) for _, f in frames])
    anchors = embed_anchors(embed_fn, manifests, split)
    return fit_centres(anchors.features, k=k, seed=seed, n_init=n_init), anchors
