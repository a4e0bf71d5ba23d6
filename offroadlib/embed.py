"""Encoding windows of one image with a trained encoder (anchor sets: :mod:`offroadlib.evaluate`)."""
from __future__ import annotations

import numpy as np
import torch

from .checks import check_shape
from .errors import OffroadError
from .patches import compose, to_image_tensor

__all__ = ["embed_boxes", "EncoderEmbed", "encoder_embed_fn"]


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


class EncoderEmbed:
    """:data:`EmbedFn` of a trained (or random) encoder: ``(image (H, W, 3), centers (N, 2)) -> (N, D)``."""

    def __init__(self, model, cfg, batch: int = 4096) -> None:
        self.model, self.cfg, self.batch = model, cfg, int(batch)
        self.fg_size = int(round(cfg.fg_size))

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        return embed_boxes(self.model, image, centers, self.cfg, self.batch)


def encoder_embed_fn(model, cfg, batch: int = 4096) -> EncoderEmbed:
    """Wrap a :class:`~offroadlib.encoder.PatchEncoder` and its ``TrainConfig`` as an :data:`EmbedFn`.

    Examples:
        >>> from offroadlib.baselines import random_encoder
        >>> from offroadlib.config import TrainConfig
        >>> cfg = TrainConfig(fg_size=8, input_size=32, width=0.25, dim=8)
        >>> fn = encoder_embed_fn(random_encoder(cfg, seed=0), cfg)
        >>> z = fn(np.zeros((40, 40, 3), np.uint8), np.array([[10.0, 10.0], [30.0, 20.0]]))
        >>> z.shape, fn.fg_size
        ((2, 8), 8)
    """
    return EncoderEmbed(model, cfg, batch)
