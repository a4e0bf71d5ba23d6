"""The batched exact path: the teacher over composed windows in large batches (:class:`ExactEmbed`,
under ``torch.inference_mode``, channels-last, optionally bf16 autocast: AMX on this CPU, CUDA), and
the frozen TorchScript copies that it and the dense student run (:func:`frozen`).
"""
from __future__ import annotations

import threading
import warnings

import numpy as np
import torch

from ..errors import fail
from ..method.embed import embed_views
from ..method.patches import compose, image_key, to_image_tensor

__all__ = ["ExactEmbed", "exact_embed_fn", "frozen", "image_key", "autocast_ctx"]


def autocast_ctx(device: torch.device, bf16: bool):
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=bool(bf16))


_FROZEN_LOCK = threading.Lock()


def frozen(module: torch.nn.Module, x: torch.Tensor, bf16: bool = False):
    """An inference-only TorchScript copy of ``module`` for inputs shaped like ``x`` (traced, frozen:
    BatchNorm folded into the convolutions; oneDNN graph fusion, switched on process-wide here, fuses
    conv + ReLU after the first two or three calls), cached on the module per
    input shape, device, dtype mode and weight version (a weight update retraces). With ``bf16`` the
    eager module is returned (bf16 autocast does not go through the oneDNN graph: it fails to build);
    it is returned too when tracing or a first trial run fails."""
    cache = module.__dict__.setdefault("_offroad_frozen", {})
    version = tuple(p._version for p in module.parameters())
    key = (tuple(x.shape), str(x.device), bool(bf16))
    net = cache.get(key)
    if net is not None and cache.get("version") == version:
        return net
    with _FROZEN_LOCK:  # threads segmenting frames at once trace one copy, not one each
        if cache.get("version") != version or len(cache) > 8:  # new weights (or many shapes): start afresh
            cache.clear()
            cache["version"] = version
        if key not in cache and bf16:
            cache[key] = module
        if key not in cache:
            torch.jit.enable_onednn_fusion(True)  # process-wide: oneDNN graph fuses conv + ReLU (3-4x on CPU)
            try:
                with warnings.catch_warnings(), torch.no_grad():
                    warnings.simplefilter("ignore")
                    net = torch.jit.freeze(torch.jit.trace(module.eval(), x, check_trace=False))
                    net(x)  # trial run: graph-building errors surface here, not in the caller
                cache[key] = net
            except Exception:  # noqa: BLE001  (any tracing failure: run eagerly, same numbers)
                cache[key] = module
    return cache[key]


class ExactEmbed:
    """The teacher as a fast :data:`~offroadlib.inference.segment.EmbedFn`: composed windows in batches of ``batch``,
    ``torch.inference_mode``, channels-last, optional bf16 autocast. Same embeddings as
    :class:`offroadlib.evaluation.evaluate.EncoderEmbed` (to float32 rounding; bf16 to ~1e-2): for a model with a
    frame network the pair (:func:`~offroadlib.method.frame_net.pair`), unless ``pair=False`` (windows only)."""

    def __init__(self, model: torch.nn.Module, cfg, batch: int = 1024, bf16: bool = False,
                 channels_last: bool = True, jit: bool = True, pair: bool = True) -> None:
        from ..method.frame_net import frame_embed

        if int(batch) < 1:
            raise fail(f"batch must be >= 1, got {batch}")
        self.model, self.cfg, self.batch, self.bf16 = model.eval(), cfg, int(batch), bool(bf16)
        self.channels_last, self.jit = bool(channels_last), bool(jit)
        if self.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.fg_size = int(round(cfg.fg_size))
        self._key, self._img = None, None
        self.frame = frame_embed(model) if pair else None

    @torch.inference_mode()
    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        dev = next(self.model.parameters()).device
        key = image_key(np.asarray(image))
        if self._key != key:  # one upload per image, not per batch
            self._key, self._img = key, to_image_tensor(image, dev)[None]
        c = torch.as_tensor(np.asarray(centers, np.float32).reshape(-1, 2), device=dev)

        def one(scale: float) -> np.ndarray:
            out = np.empty((c.shape[0], self.model.dim), np.float32)
            for s in range(0, c.shape[0], self.batch):  # batches of windows
                cc = c[s:s + self.batch]
                n = cc.shape[0]
                if self.jit and n < self.batch and c.shape[0] > self.batch:  # pad the last batch: one traced shape
                    cc = torch.cat([cc, cc[-1:].expand(self.batch - n, 2)])
                x = compose(self._img, cc, torch.zeros(cc.shape[0], dtype=torch.long, device=dev),
                            self.cfg.fg_size * scale, self.cfg.bg_scale, self.cfg.input_size)
                if self.channels_last:
                    x = x.contiguous(memory_format=torch.channels_last)
                net = frozen(self.model, x, self.bf16) if self.jit else self.model
                with autocast_ctx(dev, self.bf16):
                    out[s:s + n] = net(x)[:n].float().cpu().numpy()
            return out

        from ..method.frame_net import with_frame

        return with_frame(self.frame, lambda: embed_views(one, self.cfg.view_scales), image, centers, self.model.dim)


def exact_embed_fn(model: torch.nn.Module, cfg, batch: int = 1024, bf16: bool = False, jit: bool = True,
                   pair: bool = True) -> ExactEmbed:
    """The teacher's fastest exact :data:`~offroadlib.inference.segment.EmbedFn` (see :class:`ExactEmbed`;
    ``pair=False``: the window embeddings alone, for a model with a frame network)."""
    return ExactEmbed(model, cfg, batch, bf16, jit=jit, pair=pair)
