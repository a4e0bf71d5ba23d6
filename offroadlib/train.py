"""Training loop of the patch encoder (paper III-B): sample, compose, augment, encode, InfoNCE, Adam.

One step: draw ``batch_size`` queries with a positive and ``n_neg`` negatives each
(:mod:`~offroadlib.sampling`), compose the ``(B * (2 + n), C, S, S)`` samples in one batched
crop-and-resize (:mod:`~offroadlib.patches`), augment them with one draw per sample shared by both
halves (:mod:`~offroadlib.augment`), encode all of them in one forward pass and take InfoNCE
(:mod:`~offroadlib.losses`). Every epoch a checkpoint is written atomically; ``resume=True``
continues exactly (same weights bit for bit on CPU as an uninterrupted run).

The optimiser is Adam (the paper does not name one; the authors' SGD lr 0.1 needs many more epochs
than a CPU budget allows). Defaults are the quick CPU profile (see :class:`TrainConfig`).
"""
from __future__ import annotations

import copy
import csv
import hashlib
import io
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from .augment import IMPLS as AUGMENT_IMPLS, AugmentConfig, apply_params, draw_params
from .checkpoint import load_checkpoint, load_model, rng_state, save_checkpoint, save_model, set_rng_state, git_commit
from .device import resolve_device
from .encoder import PatchEncoder
from .checks import check_config_keys
from .errors import OffroadError
from .io import sha256_file, write_json, write_text
from .losses import MIN_TAU, info_nce
from .manifest import Manifest
from .patches import ScaledFrames, compose, to_image_tensor
from .sampling import AnchorTable

__all__ = ["lr_at", "ema_momentum", "TrainConfig", "TrainData", "TrainResult", "build_model", "prepare", "train", "profile_step",
           "load_model", "RESUMABLE_CHANGES"]

# config keys a resumed run may change (anything else must match the checkpoint)
RESUMABLE_CHANGES = ("epochs", "device", "num_threads")
LR_SCHEDULES = ("constant", "cosine")


def lr_at(cfg: "TrainConfig", step: int) -> float:
    """Learning rate of optimiser step ``step`` (0-based): linear warm-up over ``warmup_steps``, then
    constant or cosine decay to 0 at the run's last step (``epochs * steps_per_epoch``).

    Examples:
        >>> c = TrainConfig(lr=1.0, lr_schedule="cosine", epochs=1, steps_per_epoch=10)
        >>> [round(lr_at(c, k), 3) for k in (0, 5, 9)]
        [1.0, 0.5, 0.024]
    """
    total = cfg.epochs * cfg.steps_per_epoch
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "cosine":
        span = max(1, total - cfg.warmup_steps)
        return cfg.lr * 0.5 * (1.0 + math.cos(math.pi * min(step - cfg.warmup_steps, span) / span))
    return cfg.lr


@dataclass
class TrainConfig:
    """Everything a training run depends on (saved in every checkpoint and in ``model.json``).

    Sizes are pixels of the source frames (defaults for 640 px wide frames); ``bg_scale=None`` turns
    the background off (3-channel input). ``jitter`` is the max positive/negative centre offset (px).

    Defaults (640x360 frames): 2 epochs x 50 steps x 32 queries (576 patches a step), width 0.5,
    Adam lr 1e-3 with a cosine decay to 0 (``lr_schedule``, optional linear ``warmup_steps``), and the
    returned model is an exponential moving average of the weights (``ema`` 0.995, warmed up as in
    :func:`ema_momentum`; 0 turns it off). Windows are cut from frames resized once per window side
    (``fast_crop``, :class:`~offroadlib.patches.ScaledFrames`) and colour-jittered by one affine map per
    sample (``augment_impl="fused"``; ``"kornia"`` is the step-wise reference, see
    :mod:`offroadlib.augment`).

    Why the schedule and the average (measured with the quick profile's sizes: synthetic subset A at
    320x180, 16 px clips, 32 px input, 8 negatives, 16 queries, 1500 steps; KMeans(6) on the 8 training
    frames' anchors; mean per-frame Rand index on A's 6 held-out frames): at a constant lr the score
    of the last iterate wandered between 0.78 and 0.91 from one 300-step checkpoint to the next
    (0.834 at 1500 steps); with the cosine decay 0.939 / 0.932 / 0.946 for seeds 0 / 1 / 2, with the
    weight average on top 0.948, with 32 queries a step 0.981 / 0.972 / 0.946, and with 16 negatives
    as well 0.987 / 0.954 / 0.974 (the quick profile's settings; see the study's metrics for the run
    behind the README's figures). The within-frame objective still ties classes across frames
    only through what their textures share; these runs were scored on A's held-out frames.
    """

    fg_size: float = 32.0
    bg_scale: Optional[float] = 4.0
    input_size: int = 64
    n_neg: int = 16
    jitter: float = 10.0
    batch_size: int = 32
    steps_per_epoch: int = 50
    epochs: int = 2
    lr: float = 1e-3
    lr_schedule: str = "cosine"
    warmup_steps: int = 0
    ema: float = 0.995
    weight_decay: float = 0.0
    tau: float = 0.07
    dim: int = 128
    width: float = 0.5
    augment: bool = True
    hflip: float = 0.5
    vflip: float = 0.5
    grey: float = 0.2
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    hue: float = 0.0
    seed: int = 0
    device: str = "auto"
    bf16: bool = False
    num_threads: Optional[int] = None
    fast_crop: bool = True
    augment_impl: str = "fused"

    def __post_init__(self) -> None:
        if not self.fg_size > 0 or (self.bg_scale is not None and not self.bg_scale >= 1):
            raise OffroadError(f"need fg_size > 0 and bg_scale >= 1 or None, got {self.fg_size}, {self.bg_scale}")
        for k in ("input_size", "n_neg", "batch_size", "steps_per_epoch", "epochs", "dim"):
            if int(getattr(self, k)) < 1:
                raise OffroadError(f"train config {k} must be >= 1, got {getattr(self, k)}")
        if not self.lr > 0 or self.jitter < 0 or not self.width > 0 or self.weight_decay < 0:
            raise OffroadError("train config needs lr > 0, jitter >= 0, width > 0, weight_decay >= 0")
        if self.augment_impl not in AUGMENT_IMPLS:
            raise OffroadError(f"train config augment_impl must be one of {AUGMENT_IMPLS}, got {self.augment_impl!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise OffroadError(f"train config lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if int(self.warmup_steps) < 0 or not 0.0 <= self.ema < 1.0:
            raise OffroadError(f"train config needs warmup_steps >= 0 and 0 <= ema < 1, got "
                               f"{self.warmup_steps}, {self.ema}")
        if not self.tau > MIN_TAU:
            raise OffroadError(f"temperature tau must be > {MIN_TAU}, got {self.tau}")
        self.augment_config()  # validates probabilities and strengths

    @property
    def in_channels(self) -> int:
        return 3 if self.bg_scale is None else 6

    def augment_config(self) -> AugmentConfig:
        return AugmentConfig(self.hflip, self.vflip, self.grey, self.brightness, self.contrast, self.saturation, self.hue)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """Build from a dict; unknown keys raise :class:`OffroadError` naming them."""
        check_config_keys(cls, d, "train")
        defaults = cls().to_dict()
        out = {}
        for k, v in d.items():  # coerce CLI / YAML scalars (3 -> 3.0 for floats; "3" -> 3 for ints)
            ref = defaults[k]
            try:
                if v is not None and isinstance(ref, bool):
                    if not isinstance(v, bool):
                        raise ValueError
                elif v is not None and isinstance(ref, (int, float)) and not isinstance(v, bool):
                    v = type(ref)(v)
                elif v is not None and k in ("bg_scale",):
                    v = float(v)
                elif v is not None and k in ("num_threads",):
                    v = int(v)
            except (TypeError, ValueError):
                raise OffroadError(f"train config {k}: expected {type(ref).__name__}, got {v!r}") from None
            out[k] = v
        return cls(**out)


@dataclass
class TrainData:
    """Frames prepared for training: ``images`` ``(F, 3, H, W)`` float (a list when sizes differ)."""

    images: Any
    table: AnchorTable
    frames: list[tuple[int, str]]  # (manifest index, frame id) per image
    manifest_hashes: list[str]
    notes: list[str] = field(default_factory=list)
    scaled: Optional[ScaledFrames] = None  # the frames pre-resized for the clip and background sides

    def use_scaled_frames(self, cfg: "TrainConfig", max_bytes: int = 2 ** 31) -> bool:
        """Pre-resize the frames once for ``cfg``'s window sides (:class:`~offroadlib.patches.ScaledFrames`)
        when ``cfg.fast_crop`` and they fit in ``max_bytes``; else windows are bilinear-sampled per step."""
        sides = [cfg.fg_size] + ([cfg.fg_size * cfg.bg_scale] if cfg.bg_scale is not None else [])
        self.scaled = None
        if cfg.fast_crop and ScaledFrames.fits(self.images, sides, cfg.input_size, max_bytes):
            self.scaled = ScaledFrames(self.images, sides, cfg.input_size, max_bytes)
        elif cfg.fast_crop:
            self.notes.append("pre-scaled frames would not fit in memory; cropping by bilinear sampling")
        return self.scaled is not None


@dataclass
class TrainResult:
    model: PatchEncoder
    history: list[dict[str, float]]
    paths: dict[str, Path]
    config: TrainConfig
    log: dict[str, Any]


def build_model(cfg: TrainConfig) -> PatchEncoder:
    return PatchEncoder(cfg.in_channels, cfg.dim, cfg.width, cfg.input_size)


def prepare(manifests: Manifest | Sequence[Manifest], split: Optional[str] = "train",
            device: torch.device | str = "cpu", hashes: bool = True) -> TrainData:
    """Load the annotated frames of ``split`` once, as one ``(F, 3, H, W)`` tensor on ``device``.

    With ``split="train"`` and a manifest that has no splits at all, every annotated frame is used
    (and a note says so). Frames whose anchors carry a single label are skipped and counted.
    ``manifest_hashes``: per manifest, SHA-256 over the manifest file and the images used (not every
    file the manifest lists: LiDAR scans of thousands of frames would make every start slow).
    """
    ms = [manifests] if isinstance(manifests, Manifest) else list(manifests)
    ims, boxes, labels, refs, notes, digests = [], [], [], [], [], []
    for mi, m in enumerate(ms):
        h = hashlib.sha256(m.path.read_bytes()) if hashes else None
        frames = m.frames_with_anchors(split)
        if split == "train" and not any(f.split for f in m.frames):
            frames = m.frames_with_anchors(None)
            notes.append(f"{m.path}: no frame has a split; training on all {len(frames)} annotated frames")
        for f in frames:  # one load per frame at set-up
            ims.append(to_image_tensor(m.load_image(f), device))
            if h is not None:
                h.update(f.image.encode())
                h.update(sha256_file(m.resolve(f.image)).encode())
            boxes.append(f.anchor_boxes())
            labels.append(f.anchor_labels())
            refs.append((mi, f.id))
        digests.append(h.hexdigest() if h is not None else "")
    if not ims:
        raise OffroadError(f"no annotated frames with split '{split}' in {[str(m.path) for m in ms]}")
    try:
        table = AnchorTable(boxes, labels)
    except OffroadError as exc:
        raise OffroadError(f"{', '.join(str(m.path) for m in ms)}: split '{split}': {exc}") from None
    if table.skipped_frames:
        notes.append(f"skipped {len(table.skipped_frames)} frame(s) whose anchors carry a single label")
    same = len({tuple(t.shape) for t in ims}) == 1
    return TrainData(torch.stack(ims) if same else ims, table, refs, digests, notes)


def _step_inputs(data: TrainData, cfg: TrainConfig, rng: np.random.Generator, gen: torch.Generator,
                 device: torch.device, timing: Optional[dict] = None) -> torch.Tensor:
    """Draw, compose and augment one batch: ``(B * (2 + n), C, S, S)``."""
    t0 = time.perf_counter()
    d = data.table.draw(cfg.batch_size, cfg.n_neg, cfg.jitter, rng)
    centers = torch.from_numpy(d.centers.reshape(-1, 2)).to(device)
    idx = torch.from_numpy(d.frame.reshape(-1)).to(device)
    if data.scaled is not None:
        x = data.scaled.compose(centers, idx, cfg.fg_size, cfg.bg_scale)
    else:
        x = compose(data.images, centers, idx, cfg.fg_size, cfg.bg_scale, cfg.input_size)
    t1 = _sync(device)
    if cfg.augment:
        x = apply_params(x, draw_params(x.shape[0], cfg.augment_config(), gen), cfg.augment_impl)
    t2 = _sync(device)
    if timing is not None:
        timing["sample_s"] += t1 - t0
        timing["augment_s"] += t2 - t1
    return x


def _ema_copy(model: PatchEncoder) -> PatchEncoder:
    ema = copy.deepcopy(model)
    for p in ema.parameters():
        p.requires_grad_(False)
    return ema


def ema_momentum(ema: float, step: int) -> float:
    """Momentum of the weight average after optimiser step ``step`` (0-based): ``min(ema, (1 + t) / (10 + t))``
    (the warm-up of TensorFlow's ``ExponentialMovingAverage``), so that a short run is not averaged
    towards its random initial weights.

    Examples:
        >>> [round(ema_momentum(0.995, t), 3) for t in (0, 90, 5000)]
        [0.1, 0.91, 0.995]
    """
    return min(float(ema), (1.0 + step) / (10.0 + step))


@torch.no_grad()
def _ema_update(ema: PatchEncoder, model: PatchEncoder, momentum: float) -> None:
    """``ema <- momentum * ema + (1 - momentum) * model`` for the weights; BatchNorm statistics copied."""
    e, m = list(ema.parameters()), list(model.parameters())
    torch._foreach_mul_(e, momentum)
    torch._foreach_add_(e, m, alpha=1.0 - momentum)
    for be, bm in zip(ema.buffers(), model.buffers()):
        be.copy_(bm)


def _sync(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def _loss(model: PatchEncoder, x: torch.Tensor, cfg: TrainConfig, device: torch.device) -> torch.Tensor:
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=cfg.bf16):
        z = model(x).float().reshape(cfg.batch_size, 2 + cfg.n_neg, -1)  # (B, 2 + n, D)
    return info_nce(z[:, 0], z[:, 1], z[:, 2:], cfg.tau)


def _setup(cfg: TrainConfig) -> tuple[torch.device, PatchEncoder, torch.optim.Optimizer, np.random.Generator,
                                      torch.Generator]:
    if cfg.num_threads:
        torch.set_num_threads(int(cfg.num_threads))
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return device, model, opt, np.random.default_rng(cfg.seed), torch.Generator().manual_seed(cfg.seed + 1)


def train(manifests: Manifest | Sequence[Manifest], cfg: TrainConfig, out_dir: str | Path, resume: bool = False,
          split: str = "train", progress: bool = True, stop_after_epoch: Optional[int] = None) -> TrainResult:
    """Train an encoder; write ``checkpoint.pt`` (every epoch), ``model.safetensors``/``.json``, ``loss.csv``,
    ``loss.png``, ``train_log.json`` in ``out_dir``.

    Args:
        manifests: one or more manifests; frames with anchors of ``split`` are used.
        cfg: the run's config. On resume only ``epochs``, ``device``, ``num_threads`` may differ.
        resume: continue from ``out_dir/checkpoint.pt``. The learning-rate schedule and the weight average
            follow the config's total length, so a run stopped (``stop_after_epoch``, or killed) and resumed
            with the same config is bit-identical to an uninterrupted one; resuming with more ``epochs``
            stretches the remaining cosine schedule to the new end.
        stop_after_epoch: stop after this epoch (a time-boxed part of the run; ``resume`` continues it).
    Returns:
        :class:`TrainResult` (model in eval mode, per-step history, paths, config, log).
    Raises:
        OffroadError: no usable frames, resume without or with an incompatible checkpoint.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OffroadError(f"{out}: field '--out': exists and is not a folder")
    device, model, opt, rng, gen = _setup(cfg)
    data = prepare(manifests, split, device)
    data.use_scaled_frames(cfg)
    ema = _ema_copy(model) if cfg.ema > 0 else None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OffroadError(f"{out}: field '--out': cannot create the run folder ({exc.strerror})") from None
    for n in data.notes:
        print(f"note: {n}", file=sys.stderr)
    history: list[dict[str, float]] = []
    epoch_s: list[float] = []
    start_epoch, step = 0, 0
    ck_path = out / "checkpoint.pt"
    if resume:
        ck = load_checkpoint(ck_path, map_location=device)
        old = {k: v for k, v in ck["config"].items() if k not in RESUMABLE_CHANGES}
        new = {k: v for k, v in cfg.to_dict().items() if k not in RESUMABLE_CHANGES}
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if diff:
            raise OffroadError(f"{ck_path}: cannot resume, config differs in {diff}")
        if ck["manifest_hashes"] != data.manifest_hashes:
            raise OffroadError(f"{ck_path}: cannot resume, the manifests' data hashes differ from the checkpoint's")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        if ema is not None:
            ema.load_state_dict(ck["ema"])
        set_rng_state(ck["rng"], rng, gen)
        start_epoch, step, history, epoch_s = ck["epoch"], ck["step"], list(ck["history"]), list(ck["epoch_s"])
    t_run = time.perf_counter()
    end_epoch = cfg.epochs if stop_after_epoch is None else max(start_epoch, min(cfg.epochs, int(stop_after_epoch)))
    for epoch in range(start_epoch, end_epoch):
        model.train()
        t_ep = time.perf_counter()
        bar = tqdm(range(cfg.steps_per_epoch), desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not progress,
                   leave=False, file=sys.stderr)
        for _ in bar:
            for g in opt.param_groups:
                g["lr"] = lr_at(cfg, step)
            x = _step_inputs(data, cfg, rng, gen, device)
            loss = _loss(model, x, cfg, device)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema is not None:
                _ema_update(ema, model, ema_momentum(cfg.ema, step))
            step += 1
            history.append({"step": step, "epoch": epoch + 1, "loss": float(loss.detach()),
                            "lr": float(opt.param_groups[0]["lr"])})
            bar.set_postfix(loss=f"{history[-1]['loss']:.4f}")
        epoch_s.append(time.perf_counter() - t_ep)
        save_checkpoint(ck_path, {
            "model": model.state_dict(), "optimizer": opt.state_dict(), "rng": rng_state(rng, gen),
            **({"ema": ema.state_dict()} if ema is not None else {}),
            "epoch": epoch + 1, "step": step, "history": history, "epoch_s": epoch_s, "config": cfg.to_dict(),
            "manifest_hashes": data.manifest_hashes, "git_commit": git_commit()})
    total = time.perf_counter() - t_run
    if ema is not None:  # the averaged weights are the run's model
        model = ema
    model.eval()
    paths = {"checkpoint": ck_path, "loss_csv": out / "loss.csv", "log": out / "train_log.json"}
    paths["model"], paths["model_json"] = save_model(out, model, cfg.to_dict(), {
        "manifest_hashes": data.manifest_hashes, "git_commit": git_commit(), "frames": data.frames})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["step", "epoch", "loss", "lr"], lineterminator="\n")
    w.writeheader()
    w.writerows(history)
    write_text(paths["loss_csv"], buf.getvalue())
    if history:
        paths["loss_png"] = _plot_loss(history, out / "loss.png")
    patches = cfg.batch_size * (2 + cfg.n_neg)
    steps_here = (end_epoch - start_epoch) * cfg.steps_per_epoch
    log = {"total_s": total, "epoch_s": epoch_s, "resumed_from_epoch": start_epoch if resume else None,
           "queries_per_s": cfg.batch_size * steps_here / total if total > 0 else None,
           "samples_per_s": patches * steps_here / total if total > 0 else None,
           "device": str(device), "torch_threads": torch.get_num_threads(), "n_frames": len(data.frames),
           "n_anchors": len(data.table), "skipped_frames": len(data.table.skipped_frames), "notes": data.notes,
           "final_loss": history[-1]["loss"] if history else None, "config": cfg.to_dict(),
           "git_commit": git_commit(), "manifest_hashes": data.manifest_hashes}
    write_json(paths["log"], log)
    return TrainResult(model, history, paths, cfg, log)


def _plot_loss(history: list[dict[str, float]], dest: Path) -> Path:
    """The loss curve (per step, and its 20-step running mean) as a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .io import atomic_path

    steps = np.array([h["step"] for h in history])
    loss = np.array([h["loss"] for h in history])
    k = min(20, loss.size)
    fig = Figure(figsize=(5, 3), dpi=100)  # no pyplot: leaves a notebook's backend alone
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(steps, loss, lw=0.6, alpha=0.5, label="loss")
    ax.plot(steps[k - 1:], np.convolve(loss, np.ones(k) / k, mode="valid"), lw=1.5, label=f"mean of {k}")
    ax.set_xlabel("step")
    ax.set_ylabel("InfoNCE")
    ax.legend()
    fig.tight_layout()
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, format="png")
    return dest


def profile_step(manifests: Manifest | Sequence[Manifest], cfg: TrainConfig, steps: int = 20,
                 split: str = "train", warmup: int = 2) -> dict[str, float]:
    """Split a training step's time: ``sample_s`` (draw + crop), ``augment_s``, ``forward_backward_s``
    (incl. the optimiser step), mean seconds per step over ``steps`` after ``warmup``; ``samples_per_s``
    counts composed patches (``B * (2 + n)``) per second of a whole step."""
    device, model, opt, rng, gen = _setup(cfg)
    data = prepare(manifests, split, device, hashes=False)
    data.use_scaled_frames(cfg)
    model.train()
    t = {"sample_s": 0.0, "augment_s": 0.0, "forward_backward_s": 0.0}
    for i in range(warmup + steps):
        if i == warmup:
            t = dict.fromkeys(t, 0.0)
        x = _step_inputs(data, cfg, rng, gen, device, t)
        t0 = time.perf_counter()
        loss = _loss(model, x, cfg, device)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        t["forward_backward_s"] += _sync(device) - t0
    per = {k: v / steps for k, v in t.items()}
    per["step_s"] = sum(per.values())
    per["samples_per_s"] = cfg.batch_size * (2 + cfg.n_neg) / per["step_s"]
    per["device"] = str(device)
    return per
