"""The config vocabulary: every setting's one name and one default.

- :class:`EncoderConfig`: what inference needs (the encoder's architecture and the window it
  reads); saved with every model.
- :class:`AugmentConfig`: the augmentation draw (:mod:`offroadlib.method.augment`).
- :class:`FrameConfig`: the whole-frame network beside the window encoder (:mod:`offroadlib.method.frame_net`),
  nested in an :class:`EncoderConfig` as ``frame`` (``None``: windows only).
- :class:`TrainConfig`: an :class:`EncoderConfig` plus how to train it; nests an
  :class:`AugmentConfig` as ``augment`` (``None``: no augmentation) and takes ``steps``.
- :class:`StudyParameters`: the study's notebook parameters. A profile's ``parameters`` keys and
  the notebooks' ``parameters`` cells use exactly these names, and their defaults here are the
  notebooks' defaults (``tests/test_config.py`` checks both). Training keys take their defaults from
  :class:`TrainConfig`; ``<field>_1920`` is a pixel size at 1920 px image width, scaled to the
  frames by :func:`at_width` (``fg_size_1920`` -> ``fg_size``).

Adding a setting: a field (annotated, with a default) in its class, which :meth:`from_dict` coerces and checks;
a study parameter also goes into :class:`StudyParameters`, the profiles and the notebook cells that use it.

Files written before this vocabulary (``offroadlib-model-1`` / ``offroadlib-checkpoint-1``: flat augmentation
fields, ``augment: bool``, ``epochs``) are read through :func:`offroadlib.method.checkpoint.migrate_config`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Optional

from .checks import check_view_scales
from .config_base import _Config, _coerce  # noqa: F401  (_coerce: re-exported)
from .errors import OffroadError

__all__ = ["EncoderConfig", "AugmentConfig", "FrameConfig", "TrainConfig", "StudyParameters", "AUGMENT_IMPLS",
           "LR_SCHEDULES", "LOSSES", "ENCODER_ARCHS", "MIN_TAU", "at_width", "config_from_dict", "REFERENCE_WIDTH"]

AUGMENT_IMPLS, ENCODER_ARCHS = ("fused", "kornia"), ("alexnet", "alexnet_s2", "resnet18")
LR_SCHEDULES, LOSSES = ("constant", "cosine"), ("info_nce", "supcon")
MIN_TAU = 1e-3  # smallest InfoNCE temperature accepted (below it the logits overflow float32)
REFERENCE_WIDTH = 1920  # ``*_1920`` sizes are pixels at this image width (the paper's frames)
FRAME_BACKBONES = ("scratch", "lite0", "lite1", "lite2")  # FrameConfig.backbone: scratch and lite0.VARIANTS' keys


def at_width(size_1920: float, width: int) -> float:
    """A pixel size given at 1920 px width (``fg_size_1920``) in pixels of frames ``width`` px wide.

    Examples:
        >>> at_width(96, 320), at_width(64, 1920)
        (16.0, 64.0)
    """
    return float(size_1920) * int(width) / REFERENCE_WIDTH


@dataclass
class AugmentConfig(_Config):
    """Augmentation settings (probabilities in [0, 1], jitter strengths >= 0; hue <= 0.5)."""

    _what = "augment"
    hflip: float = 0.5
    vflip: float = 0.5
    grey: float = 0.2
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    hue: float = 0.0
    rot90: float = 0.0  # a quarter turn's probability; 0.5 with both flips at 0.5: the square's 8 symmetries alike
    blur: float = 0.0  # Gaussian blur, sigma drawn in [0, blur] input pixels per sample (0: none)

    def __post_init__(self) -> None:
        for k in ("hflip", "vflip", "grey", "rot90"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise OffroadError(f"augment {k} is a probability in [0, 1], got {getattr(self, k)}")
        for k in ("brightness", "contrast", "saturation", "blur"):
            if getattr(self, k) < 0:
                raise OffroadError(f"augment {k} must be >= 0, got {getattr(self, k)}")
        if not 0.0 <= self.hue <= 0.5:
            raise OffroadError(f"augment hue must lie in [0, 0.5], got {self.hue}")


@dataclass
class FrameConfig(_Config):
    """The whole-frame network (:mod:`offroadlib.method.frame_net`): its output ``dim``, the frame's width in its
    input (``work_width`` px), and its training on the anchors (crops of ``crop_min``-1 of the frame's area resized
    to ``crop_width`` px wide, flip probabilities, ``points`` per anchor box, temperature, steps of
    ``batch_frames`` frames, Adam ``lr`` on a cosine schedule; ``jitter``: kornia's colour jiggle of the crops,
    brightness / contrast / saturation strength, 0 = none; ``region_points``: points per anchor drawn from its
    Felzenszwalb region, 0 = none; ``backbone``: ``scratch`` (the network of :mod:`~offroadlib.method.frame_net`) or
    ``lite0`` (EfficientNet-Lite0 started from its ImageNet weights, :mod:`~offroadlib.method.lite0`, its BatchNorm
    statistics kept, its learning rate ``backbone_lr`` times ``lr``; ``lite1``, ``lite2``: its larger siblings);
    ``freeze``: how many of the ImageNet backbone's four stages, from the stem on, keep their loaded weights (not
    trained; 0 none, 4 all);
    ``weight``: the frame's share of the pair's cosine (:func:`~offroadlib.method.frame_net.pair`; 0.5 the mean,
    1 the frame's alone). Defaults: the rows of ``docs/experiments``."""

    _what = "frame"
    dim: int = 32
    work_width: int = 512
    crop_width: int = 480
    crop_min: float = 0.4
    hflip: float = 0.5
    vflip: float = 0.0
    points: int = 8
    tau: float = 0.1
    steps: int = 600
    batch_frames: int = 4
    lr: float = 1e-3
    jitter: float = 0.0
    region_points: int = 0
    backbone: str = "scratch"
    backbone_lr: float = 0.1
    freeze: int = 0
    weight: float = 0.5

    def __post_init__(self) -> None:
        small = [k for k in ("dim", "points", "steps", "batch_frames") if int(getattr(self, k)) < 1]
        if small or int(self.work_width) < 32 or int(self.crop_width) < 32 or not 0 < self.crop_min <= 1 \
                or not (0 <= self.hflip <= 1 and 0 <= self.vflip <= 1) or not self.tau > MIN_TAU or not self.lr > 0 \
                or not 0 <= self.jitter < 1 or int(self.region_points) < 0 \
                or self.backbone not in FRAME_BACKBONES or not self.backbone_lr >= 0 \
                or not 0 < self.weight <= 1 or not 0 <= int(self.freeze) <= 4 \
                or (int(self.freeze) and self.backbone == "scratch"):
            raise OffroadError(f"frame config needs dim, points, steps, batch_frames >= 1 (got {small or 'ok'}), "
                               f"work_width, crop_width >= 32, 0 < crop_min <= 1, flip probabilities, tau > {MIN_TAU}, "
                               f"lr > 0, 0 <= jitter < 1, region_points >= 0, backbone scratch or lite0-2, "
                               f"backbone_lr >= 0, 0 < weight <= 1, freeze 0-4 (an ImageNet backbone's stages); "
                               f"got {self}")


@dataclass
class EncoderConfig(_Config):
    """What a trained encoder needs at inference (saved with the model; :func:`offroadlib.method.encoder.build_model`).

    Sizes are pixels of the source frames (defaults for 640 px wide frames): the clip side ``fg_size``,
    the background window ``bg_scale`` times the clip (``None``: no background, 3-channel input), both
    resized to ``input_size``; the encoder's output dimension ``dim`` and channel multiplier ``width``.
    ``view_scales``: clip scales a window is embedded at (:func:`~offroadlib.method.embed.embed_views`);
    ``frame``: the whole-frame network whose features join the window's (:mod:`offroadlib.method.frame_net`).
    """

    _what = "encoder"
    fg_size: float = 32.0
    bg_scale: Optional[float] = 4.0
    input_size: int = 64
    dim: int = 128
    width: float = 0.5
    arch: str = "alexnet"  # the paper's; one of ENCODER_ARCHS (offroadlib.method.encoder builds each)
    view_scales: tuple[float, ...] = (1.0,)  # (1.0,): the paper's one view; training always sees scale 1
    frame: Optional[FrameConfig] = None  # a whole-frame network beside the windows (None: windows only)

    def __post_init__(self) -> None:
        self.view_scales = check_view_scales(self.view_scales, f"{self._what} config")
        if isinstance(self.frame, dict):
            self.frame = FrameConfig.from_dict(self.frame)
        if self.frame is not None and not isinstance(self.frame, FrameConfig):
            raise OffroadError(f"{self._what} config frame: expected a mapping of FrameConfig fields or null, "
                               f"got {self.frame!r}")
        if self.arch not in ENCODER_ARCHS:
            raise OffroadError(f"{self._what} config arch must be one of {', '.join(ENCODER_ARCHS)}, got {self.arch!r}")
        if not self.fg_size > 0 or (self.bg_scale is not None and not self.bg_scale >= 1):
            raise OffroadError(f"need fg_size > 0 and bg_scale >= 1 or None, got {self.fg_size}, {self.bg_scale}")
        for k in ("input_size", "dim"):
            if int(getattr(self, k)) < 1:
                raise OffroadError(f"{self._what} config {k} must be >= 1, got {getattr(self, k)}")
        if not self.width > 0:
            raise OffroadError(f"{self._what} config needs width > 0, got {self.width}")

    @property
    def in_channels(self) -> int:
        return 3 if self.bg_scale is None else 6

    def encoder_config(self) -> "EncoderConfig":
        """The :class:`EncoderConfig` part (itself for an encoder config)."""
        names = {f.name for f in fields(EncoderConfig)}
        return EncoderConfig(**{k: v for k, v in asdict(self).items() if k in names})


@dataclass
class TrainConfig(EncoderConfig):
    """Everything a training run depends on (saved in every checkpoint and in ``model.json``).

    The encoder's fields (:class:`EncoderConfig`), then: ``n_neg`` negatives per query, ``jitter``
    the max positive/negative centre offset (px), ``batch_size`` queries a step, ``steps`` optimiser
    steps in all with a checkpoint every ``steps_per_epoch``; Adam ``lr`` with a cosine decay to 0
    (``lr_schedule``, optional linear ``warmup_steps``), InfoNCE temperature ``tau``; the returned
    model is an exponential moving average of the weights (``ema``; 0 turns it off). ``augment`` is
    the augmentation draw (``None``: none), applied by ``augment_impl`` (``"fused"``: one affine colour
    map per sample; ``"kornia"``: the step-wise reference, see :mod:`offroadlib.method.augment`). Windows are
    cut from frames resized once per window side (``fast_crop``, :class:`~offroadlib.method.patches.ScaledFrames`).

    These defaults are the library's (640 px frames, a short CPU run); the study's profiles set their own sizes
    (``offroadlib/profiles/*.yaml``). Why the cosine schedule and the weight average: ``docs/experiments/README.md``.
    """

    _what = "train"
    n_neg: int = 16
    jitter: float = 10.0
    batch_size: int = 32
    steps: int = 100
    steps_per_epoch: int = 50
    lr: float = 1e-3
    lr_schedule: str = "cosine"
    warmup_steps: int = 0
    ema: float = 0.995
    weight_decay: float = 0.0
    tau: float = 0.07
    loss: str = "info_nce"  # eq. (1); "supcon": every same-frame pair of a step (offroadlib.method.losses)
    augment: Optional[AugmentConfig] = field(default_factory=AugmentConfig)
    augment_impl: str = "fused"
    fast_crop: bool = True
    seed: int = 0
    device: str = "auto"
    bf16: bool = False
    num_threads: Optional[int] = None

    def __post_init__(self) -> None:
        super().__post_init__()
        for k in ("n_neg", "batch_size", "steps", "steps_per_epoch"):
            if int(getattr(self, k)) < 1:
                raise OffroadError(f"train config {k} must be >= 1, got {getattr(self, k)}")
        if not self.lr > 0 or self.jitter < 0 or self.weight_decay < 0:
            raise OffroadError("train config needs lr > 0, jitter >= 0, width > 0, weight_decay >= 0")
        for k, allowed in (("augment_impl", AUGMENT_IMPLS), ("lr_schedule", LR_SCHEDULES), ("loss", LOSSES)):
            if getattr(self, k) not in allowed:
                raise OffroadError(f"train config {k} must be one of {allowed}, got {getattr(self, k)!r}")
        if int(self.warmup_steps) < 0 or not 0.0 <= self.ema < 1.0:
            raise OffroadError(f"train config needs warmup_steps >= 0, 0 <= ema < 1; got {self.warmup_steps}, {self.ema}")
        if not self.tau > MIN_TAU:
            raise OffroadError(f"temperature tau must be > {MIN_TAU}, got {self.tau}")
        if self.augment is not None and not isinstance(self.augment, AugmentConfig):
            raise OffroadError(f"train config augment: expected an AugmentConfig or None, got {self.augment!r}")

    @property
    def epochs(self) -> int:
        """Checkpoint intervals: ``ceil(steps / steps_per_epoch)`` (the last one may be shorter)."""
        return math.ceil(self.steps / self.steps_per_epoch)


def config_from_dict(d: dict[str, Any]) -> EncoderConfig:
    """The config a model file holds: an :class:`EncoderConfig` when ``d`` has only encoder keys, else
    a :class:`TrainConfig` (unknown keys and bad values raise :class:`OffroadError` naming them)."""
    enc = {f.name for f in fields(EncoderConfig)}
    return EncoderConfig.from_dict(d) if isinstance(d, dict) and set(d) <= enc else TrainConfig.from_dict(d)


@dataclass(frozen=True)
class StudyParameters(_Config):
    """The one list of names a profile's ``parameters`` and the notebooks' ``parameters`` cells may use, with the
    notebooks' defaults (``make lab``). Profiles set the study's sizes; the runner sets ``run_dir``, ``manifests``.

    Training keys are :class:`TrainConfig` fields (their defaults are its defaults) except
    ``fg_size_1920`` (``fg_size`` at 1920 px width), ``variant`` (:mod:`offroadlib.method.variants`) and ``bf16``
    (auto / on / off, resolved per device: :func:`offroadlib.device.use_bf16`);
    ``cross_*`` are the cross-scene variants' (notebook 07), ``real_*`` the real-data notebook's (08).
    """

    _what = "study"
    seed: int = TrainConfig.seed
    seeds: tuple = (0, 1, 2)  # training seeds of the main model (headline numbers: mean and spread over them)
    device: str = TrainConfig.device
    bf16: str = "off"             # notebooks 02, 07, 08: bf16 autocast (auto: where the CPU has native bf16)
    variant: str = "BG256"
    fg_size_1920: float = EncoderConfig.fg_size * REFERENCE_WIDTH / 640  # 96: the 640 px default
    input_size: int = EncoderConfig.input_size
    n_neg: int = TrainConfig.n_neg
    batch_size: int = TrainConfig.batch_size
    steps: int = TrainConfig.steps
    lr: float = TrainConfig.lr
    tau: float = TrainConfig.tau
    dim: int = EncoderConfig.dim
    K: int = 6
    k_sweep: tuple = (2, 3, 4, 5, 6, 7, 8, 9, 10)
    stride: int = 6
    segmentation_path: str = "fast"
    distill_steps: int = 300
    n_seg_frames: int = 6
    map_cell_m: float = 0.5
    map_size_m: float = 60.0
    cross_variants: tuple = ("base", "base_DA", "BG192", "BG256", "BG320")
    cross_steps: int = 120
    cross_seeds: tuple = (0, 1)  # training seeds per cross-scene variant (bootstrap intervals over frames and seeds)
    cross_n_neg: int = TrainConfig.n_neg
    cross_batch_size: int = 16
    cross_seg_frames: int = 2
    real_data_dir: str = "../shared/data"
    real_steps: int = 150
    real_test_sequences: tuple = ("trail-6", "trail-9", "village", "park-2")
    real_stride_1920: int = 24
    recipe: str = ""              # notebooks 02 and 08: a profile whose recipe trains the main model ("" = variant)
    recipe_overrides: dict = field(default_factory=dict)   # that recipe's values changed (train --set)
    recipe_ablation: dict = field(default_factory=dict)    # 02 / 03: the same seeds again with these changed
    superpixels: str = ""         # notebook 04: "" | slic | felzenszwalb refinement beside the raw pixel scores
