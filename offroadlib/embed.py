"""Encoding boxes and anchors with a trained encoder (used by clustering, segmentation, notebooks)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch

from .checks import check_shape
from .errors import OffroadError
from .manifest import Manifest
from .patches import box_centers, compose, to_image_tensor

__all__ = ["embed_boxes", "embed_anchors", "AnchorSet"]


@torch.no_grad()
def embed_boxes(model: torch.nn.Module, image: np.ndarray | torch.Tensor, centers: np.ndarray | torch.Tensor,
                cfg, batch: int = 4096) -> np.ndarray:
    """Encode windows centred at ``centers`` of one image: ``(N, D)`` float32 unit vectors.

    Args:
        model: a :class:`~offroadlib.encoder.PatchEncoder` (put in eval mode here; runs on its device).
        image: ``(H, W, 3)`` uint8 or a ``(3, H, W)`` tensor (uint8, or float in [0, 1]).
        centers: ``(N, 2)`` ``[x, y]`` pixels.
        cfg: a :class:`~offroadlib.config.TrainConfig` (``fg_size``, ``bg_scale``, ``input_size``).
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
    out = np.empty((c.shape[0], model.dim), np.float32)
    for s in range(0, c.shape[0], batch):  # batches of windows, not single windows
        cc = c[s:s + batch]
        x = compose(img[None], cc, torch.zeros(cc.shape[0], dtype=torch.long, device=dev), cfg.fg_size,
                    cfg.bg_scale, cfg.input_size)
        out[s:s + batch] = model(x).float().cpu().numpy()
    return out


@dataclass
class AnchorSet:
    """Encoded anchors. ``features`` ``(N, D)`` float32, ``labels`` ``(N,)`` int64 (per-frame ids),
    ``frame_ids`` ``(N,)`` str, ``frame_index`` ``(N,)`` int (a running index over the frames used),
    ``centers`` ``(N, 2)`` float32, ``manifest_index`` ``(N,)`` int into ``manifests``."""

    features: np.ndarray
    labels: np.ndarray
    frame_ids: np.ndarray
    frame_index: np.ndarray
    centers: np.ndarray
    manifest_index: np.ndarray
    manifests: list[Manifest]

    def __len__(self) -> int:
        return int(self.labels.shape[0])


def embed_anchors(model: torch.nn.Module, manifest_or_list: Manifest | Sequence[Manifest], cfg,
                  split: Optional[str] = "train", batch: int = 4096) -> AnchorSet:
    """Encode every anchor of the frames of ``split`` (``None``: every annotated frame) at its box centre."""
    ms = [manifest_or_list] if isinstance(manifest_or_list, Manifest) else list(manifest_or_list)
    feats, labs, fids, fidx, cens, midx = [], [], [], [], [], []
    k = 0
    for mi, m in enumerate(ms):
        for f in m.frames_with_anchors(split):  # one pass per frame; the frame's anchors in one batch
            c = box_centers(f.anchor_boxes())
            feats.append(embed_boxes(model, m.load_image(f), c, cfg, batch))
            labs.append(f.anchor_labels())
            fids.append(np.full(len(c), f.id, dtype=object))
            fidx.append(np.full(len(c), k))
            cens.append(c)
            midx.append(np.full(len(c), mi))
            k += 1
    if not feats:
        raise OffroadError(f"no annotated frames with split '{split}' in {[str(m.path) for m in ms]}")
    return AnchorSet(np.concatenate(feats), np.concatenate(labs), np.concatenate(fids).astype(str),
                     np.concatenate(fidx), np.concatenate(cens), np.concatenate(midx), ms)
