"""The real-frames recipe: pretrain on every frame of the drive, fine-tune on anchors, K-means centres.

One function, :func:`train_recipe`, is what ``python -m offroadlib train --profile real`` and the
real profile's notebooks run, so that a user and an outside evaluation get the same model from
the same data. Sizes are given at 1920 px image width and scaled to the manifest's width
(``clip_1920``: the foreground clip side; background = ``bg_scale`` x clip; ``jitter_1920``), so any
camera resolution gets windows that cover the same share of the image.

Run folder written (the project's run-folder contract):
``RUN/model/`` (``model.safetensors`` + ``model.json``, loadable by
:func:`offroadlib.method.checkpoint.load_model`), ``RUN/clusters/centres.npz``
(:func:`offroadlib.method.cluster.save_centres`: K-means on the TRAINING anchors, embedded through
:func:`offroadlib.method.embed.embed_anchors`), ``RUN/pretrain.json`` and ``RUN/recipe.json``.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from ..checks import check_config_keys, check_view_scales
from ..config import _Config
from ..device import BF16_SETTINGS, use_bf16
from ..errors import OffroadError
from ..io import write_json
from ..data.manifest import Manifest

__all__ = ["Recipe", "recipe_from_profile", "train_recipe"]


@dataclass
class Recipe(_Config):
    """The real profile's training vocabulary (``profiles/real.yaml`` keys; ``train --set KEY=VALUE``).
    ``to_dict`` and ``defaults`` come from the config dataclasses; ``from_dict`` checks keys only.

    Defaults are the recipe chosen on validation frames (README, "Real frames": one row per choice).
    """

    _what = "recipe"

    clip_1920: float = 160.0      # foreground clip side at 1920 px width
    bg_scale: Optional[float] = 4.0
    jitter_1920: float = 30.0
    input_size: int = 32
    arch: str = "alexnet_s2"
    width: float = 0.5
    dim: int = 64
    steps: int = 300
    batch_size: int = 16
    n_neg: int = 8
    lr: float = 1e-3
    weight_decay: float = 0.0     # Adam's L2 weight decay (TrainConfig.weight_decay)
    tau: float = 0.07
    loss: str = "info_nce"        # TrainConfig.loss: eq. (1), or "supcon" (every same-frame pair of a step)
    pretrain_steps: int = 0       # off by default (validation, README); the study trains every seed with it too
    pretrain_batch: int = 64
    pretrain_tau: float = 0.1
    pretrain_shift: float = 0.5
    hue: float = 0.0              # no colour jitter on real frames (validation, README)
    brightness: float = 0.0       # colour jitter strengths and the greyscale probability (AugmentConfig)
    contrast: float = 0.0
    saturation: float = 0.0
    grey: float = 0.0
    hflip: float = 0.5            # flip probabilities of the anchor training (the authors' code: 0.5 each)
    vflip: float = 0.5
    rot90: float = 0.0            # a quarter turn's probability (AugmentConfig.rot90)
    blur: float = 0.0             # Gaussian blur's largest sigma, input pixels (AugmentConfig.blur)
    view_scales: tuple = (1.0, 1.5)  # windows embedded at 1x and 1.5x the clip, averaged (validation, README)
    frame_steps: int = 600        # the whole-frame network beside the windows (0: windows only; validation, README)
    frame_dim: int = 32
    frame_width: int = 512        # the frame's width in the network's input (crops: 15/16 of it); 384, 768: lower
    frame_crop_min: float = 0.4   # its training crops: 40-100 % of the frame's area
    frame_vflip: float = 0.0      # upside-down mirroring of its crops (0.5: lower on validation)
    frame_jitter: float = 0.0     # colour jiggle of its crops (FrameConfig.jitter); 0.2: +0.019 [-0.020, +0.055]
    frame_region_points: int = 0  # points per anchor from its Felzenszwalb region (FrameConfig.region_points); 8: lower
    frame_backbone: str = "lite0"    # its network: lite0 from ImageNet weights (FrameConfig.backbone), or scratch
    frame_backbone_lr: float = 0.1   # lite0's learning rate, times the head's
    frame_freeze: int = 0            # lite0's leading stages kept at their ImageNet weights (FrameConfig.freeze)
    frame_weight: float = 1.0        # the frame network's share of the pair's cosine (1: its embedding alone)
    frame_bf16: str = "auto"      # its training under bf16 autocast, as bf16 (nine seeds, validation: docs/experiments)
    K: int = 6
    seed: int = 0
    bf16: str = "auto"            # auto: on where the CPU has native bf16 (AMX / AVX512-BF16), else off
    device: str = "auto"
    num_threads: Optional[int] = None

    def __post_init__(self) -> None:
        self.view_scales = check_view_scales(self.view_scales, "recipe")
        for key in ("bf16", "frame_bf16"):
            if getattr(self, key) not in BF16_SETTINGS:
                raise OffroadError(f"recipe {key} must be auto, on or off, got {getattr(self, key)!r}")
        if int(self.K) < 2 or int(self.steps) < 1 or int(self.pretrain_steps) < 0 or not self.clip_1920 > 0 \
                or int(self.frame_steps) < 0:
            raise OffroadError(f"recipe needs K >= 2, steps >= 1, pretrain_steps >= 0, clip_1920 > 0, "
                               f"frame_steps >= 0; got {self.K}, {self.steps}, {self.pretrain_steps}, "
                               f"{self.clip_1920}, {self.frame_steps}")
        self.frame_config()  # checks the frame network's values

    def use_bf16(self, device: torch.device) -> bool:
        return use_bf16(self.bf16, device)

    def train_config(self, image_width: int, device: Optional[torch.device] = None):
        """The :class:`~offroadlib.method.train.TrainConfig` for frames ``image_width`` px wide."""
        from ..config import TrainConfig, at_width
        from ..device import resolve_device

        dev = device if device is not None else resolve_device(self.device)
        return TrainConfig(fg_size=max(4.0, at_width(self.clip_1920, image_width)), bg_scale=self.bg_scale,
                           jitter=at_width(self.jitter_1920, image_width), input_size=self.input_size,
                           arch=self.arch, width=self.width, dim=self.dim, view_scales=self.view_scales,
                           n_neg=self.n_neg,
                           batch_size=self.batch_size, steps=int(self.steps), steps_per_epoch=min(50, int(self.steps)),
                           lr=self.lr, weight_decay=self.weight_decay, tau=self.tau, loss=self.loss,
                           augment=self._augment(), seed=self.seed,
                           device=str(dev), bf16=self.use_bf16(dev), num_threads=self.num_threads)

    def _augment(self, **kw):
        from ..config import AugmentConfig

        base = dict(hue=self.hue, brightness=self.brightness, contrast=self.contrast, saturation=self.saturation,
                    grey=self.grey, hflip=self.hflip, vflip=self.vflip, rot90=self.rot90, blur=self.blur)
        return AugmentConfig(**{**base, **kw})

    def frame_config(self):
        """The :class:`~offroadlib.config.FrameConfig` of the whole-frame network, or None (``frame_steps`` 0)."""
        from ..config import FrameConfig

        if int(self.frame_steps) == 0:
            return None
        w = int(self.frame_width)
        return FrameConfig(dim=int(self.frame_dim), work_width=w, crop_width=max(32, w * 15 // 16),
                           steps=int(self.frame_steps), crop_min=float(self.frame_crop_min),
                           vflip=float(self.frame_vflip), jitter=float(self.frame_jitter),
                           region_points=int(self.frame_region_points), backbone=str(self.frame_backbone),
                           backbone_lr=float(self.frame_backbone_lr), freeze=int(self.frame_freeze),
                           weight=float(self.frame_weight))

    def pretrain_config(self):
        from .pretrain import PretrainConfig

        return PretrainConfig(steps=self.pretrain_steps, batch_size=self.pretrain_batch, lr=self.lr,
                              tau=self.pretrain_tau, shift=self.pretrain_shift,
                              augment=self._augment(vflip=0.0))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Recipe":
        check_config_keys(cls, d, "recipe")
        try:
            return cls(**d)
        except TypeError as exc:
            raise OffroadError(f"recipe: {exc}") from None


def recipe_from_profile(profile: str = "real", overrides: Optional[dict[str, Any]] = None) -> Recipe:
    """The :class:`Recipe` of a profile's ``recipe`` mapping (shipped ``offroadlib/profiles/<name>.yaml``, or a
    YAML file path) plus ``overrides``.

    Raises:
        OffroadError: no such profile, or one without a ``recipe`` mapping.
    """
    from importlib import resources

    from ..io import read_yaml

    path = Path(str(resources.files("offroadlib") / "profiles" / f"{profile}.yaml"))
    if not path.is_file():
        path = Path(profile)
    if not path.is_file():
        raise OffroadError(f"unknown profile '{profile}' (a shipped profile name such as 'real', or a YAML file)")
    prof = read_yaml(path) or {}
    base = dict(prof.get("recipe") or {}) if isinstance(prof, dict) else {}
    if not base:
        raise OffroadError(f"profile '{profile}' has no 'recipe' mapping (the real profile has one)")
    return Recipe.from_dict({**base, **(overrides or {})})


def train_recipe(manifests: Manifest | Sequence[Manifest], recipe: Recipe, out_dir: str | Path,
                 progress: bool = False, model_dir: Optional[str | Path] = None) -> dict[str, Any]:
    """Pretrain (all frames of the ``train`` split, labelled or not; every frame of a manifest without
    splits), fine-tune on the training anchors, train the whole-frame network on them (``frame_steps``;
    :mod:`offroadlib.method.frame_net`) and save it in the model as its ``frame_net``, fit K-means centres on the
    training anchors' (pair) embeddings; write the run folder. With ``frame_weight`` 1 the frame network alone is
    the embedding: the windows are then neither pretrained nor fine-tuned (saved at their seeded start, the log's
    ``windows_trained`` False), since their part of the pair is zero whatever they hold.

    Returns:
        ``{"model", "config" (TrainConfig), "centres" (K, D), "paths", "pretrain" (log), "train" (log),
        "result" (the fine-tuning's :class:`~offroadlib.method.train.TrainResult`: its model, log
        and per-step history), "seconds"}``.
    Raises:
        OffroadError: no frames, no annotated training frames, bad recipe.

    ``model_dir`` puts the model elsewhere than ``out_dir/model`` (the study's per-seed model folders).
    """
    from .cluster import fit_centres, save_centres
    from ..device import resolve_device
    from .embed import embed_anchors, encoder_embed_fn
    from .pretrain import pretrain, pretrain_frames
    from .encoder import build_model
    from .train import train

    ms = [manifests] if isinstance(manifests, Manifest) else list(manifests)
    if not ms:
        raise OffroadError("train_recipe needs at least one manifest")
    out = Path(out_dir)
    t0 = time.perf_counter()
    dev = resolve_device(recipe.device)
    if recipe.num_threads:
        torch.set_num_threads(int(recipe.num_threads))
    cfg = recipe.train_config(ms[0].calibration.width, dev)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg).to(dev)
    fcfg = recipe.frame_config()
    alone = fcfg is not None and float(fcfg.weight) == 1.0  # the frame network alone: the windows' part is zero
    pcfg = recipe.pretrain_config()
    pcfg = dataclasses.replace(pcfg, steps=0) if alone else pcfg
    frames = pretrain_frames(ms, ("train", None), pcfg.max_frames, recipe.seed)
    plog = pretrain(model, frames, cfg, pcfg, seed=recipe.seed, progress=progress)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()} if pcfg.steps else None
    split = "train" if any(f.split for m in ms for f in m.frames) else None
    mdir = Path(model_dir) if model_dir is not None else out / "model"
    res = train(ms, cfg, mdir, split=split or "train", progress=progress, init_state=state, untrained=alone)
    res.log["pretrain"] = {k: v for k, v in plog.items() if k != "history"}
    res.log["windows_trained"] = not alone
    flog = None
    if fcfg is not None:  # the whole-frame network, saved in the model beside the windows
        cfg, flog = _attach_frame(res, ms, split, recipe, dev, mdir, progress)
    anchors = embed_anchors(encoder_embed_fn(res.model, cfg), ms, split)
    centres = fit_centres(anchors.features, k=recipe.K, seed=recipe.seed)
    paths = {"model": mdir, "centres": out / "clusters" / "centres.npz",
             "pretrain": out / "pretrain.json", "recipe": out / "recipe.json"}
    save_centres(paths["centres"], centres, {"K": recipe.K, "seed": recipe.seed, "n_anchors": len(anchors),
                                             "fitted_on": "training anchors",
                                             "image_width": int(ms[0].calibration.width)})
    write_json(paths["pretrain"], {k: v for k, v in plog.items() if k != "history"} |
               {"loss_first": plog["history"][0] if plog["history"] else None,
                "loss_last": float(np.mean(plog["history"][-20:])) if plog["history"] else None})
    secs = time.perf_counter() - t0
    write_json(paths["recipe"], {"recipe": recipe.to_dict(), "train_config": cfg.to_dict(), "seconds": secs,
                                 "pretrain_frames": len(frames),
                                 "frame_net": flog and {k: v for k, v in flog.items() if k != "history"},
                                 "train_frames": int(len(np.unique(anchors.frame_index)))})
    return {"model": res.model, "config": cfg, "centres": centres, "paths": paths, "pretrain": plog,
            "train": res.log, "result": res, "seconds": secs, "frame_net": flog}


def _attach_frame(res, ms: Sequence[Manifest], split: Optional[str], recipe: Recipe, dev, mdir: Path, progress: bool):
    """Train the frame network on the ``split`` frames' anchors, make it the fine-tuned model's ``frame_net`` and
    save the model again with it; returns ``(config with frame, log)``."""
    from .checkpoint import save_model
    from .frame_train import train_frame_net
    from ..io import read_json

    fcfg = recipe.frame_config()
    items = [(m.load_image(f), f.anchor_boxes(), f.anchor_labels()) for m in ms for f in m.frames_with_anchors(split)]
    frame_net, flog = train_frame_net(items, fcfg, seed=recipe.seed, device=dev, progress=progress,
                                      bf16=use_bf16(recipe.frame_bf16, dev))
    cfg = dataclasses.replace(res.config, frame=fcfg)
    res.model.frame_net = frame_net.to(dev).eval()
    res.config = cfg
    res.log["frame_net"] = flog
    meta = read_json(mdir / "model.json")
    save_model(mdir, res.model, cfg.to_dict(), {k: v for k, v in meta.items() if k not in ("format", "config")})
    return cfg, flog


def replace(recipe: Recipe, **kw) -> Recipe:
    """A copy of ``recipe`` with some fields changed (validated)."""
    return dataclasses.replace(recipe, **kw)
