"""Training loop of the patch encoder (paper III-B): sample, compose, augment, encode, InfoNCE, Adam.

One step: draw ``batch_size`` queries with a positive and ``n_neg`` negatives each
(:mod:`~offroadlib.method.sampling`), compose the ``(B * (2 + n), C, S, S)`` samples in one batched
crop-and-resize (:mod:`~offroadlib.method.patches`), augment them with one draw per sample shared by both
halves (:mod:`~offroadlib.method.augment`), encode all of them in one forward pass and take InfoNCE
(:mod:`~offroadlib.method.losses`). Every ``steps_per_epoch`` steps a checkpoint is written atomically; ``resume=True``
continues exactly (same weights bit for bit on CPU as an uninterrupted run).

The optimiser is Adam (the paper does not name one; the authors' SGD lr 0.1 needs many more epochs
than a CPU budget allows). The settings are a :class:`~offroadlib.config.TrainConfig`; the frames and
each step's batch come from :mod:`~offroadlib.method.train_data`, the weight average from
:mod:`~offroadlib.method.ema`.
"""
from __future__ import annotations

import csv
import io
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch

from .checkpoint import load_checkpoint, rng_state, save_checkpoint, save_model, set_rng_state
from ..config import TrainConfig
from ..device import resolve_device
from .encoder import UnitEncoder, build_model
from ..errors import OffroadError
from ..gitinfo import git_commit
from ..io import write_json, write_text
from .losses import frame_supcon, info_nce
from ..data.manifest import Manifest
from ..schedule import adam, cosine_decay
from .ema import ema_copy, ema_momentum, ema_update
from .train_data import prepare, step_inputs, sync

__all__ = ["lr_at", "TrainResult", "train", "profile_step", "RESUMABLE_CHANGES"]

# config keys a resumed run may change (anything else must match the checkpoint)
RESUMABLE_CHANGES = ("steps", "device", "num_threads")


def lr_at(cfg: "TrainConfig", step: int) -> float:
    """Learning rate of optimiser step ``step`` (0-based): linear warm-up over ``warmup_steps``, then
    constant or cosine decay to 0 at the run's last step (``steps``).

    Examples:
        >>> c = TrainConfig(lr=1.0, lr_schedule="cosine", steps=10)
        >>> [round(lr_at(c, k), 3) for k in (0, 5, 9)]
        [1.0, 0.5, 0.024]
    """
    total = cfg.steps
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "cosine":
        span = max(1, total - cfg.warmup_steps)
        return cosine_decay(cfg.lr, step - cfg.warmup_steps, span)
    return cfg.lr


@dataclass
class TrainResult:
    model: UnitEncoder
    history: list[dict[str, float]]
    paths: dict[str, Path]
    config: TrainConfig
    log: dict[str, Any]


def _loss(model: UnitEncoder, x: torch.Tensor, ids: torch.Tensor, cfg: TrainConfig,
          device: torch.device) -> torch.Tensor:
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=cfg.bf16):
        z = model(x).float()  # (B (2 + n), D)
    if cfg.loss == "supcon":  # every same-frame pair of the step (ids: [frame, group] per sample)
        return frame_supcon(z, ids[:, 1], ids[:, 0], cfg.tau)
    z = z.reshape(cfg.batch_size, 2 + cfg.n_neg, -1)  # (B, 2 + n, D)
    return info_nce(z[:, 0], z[:, 1], z[:, 2:], cfg.tau)


def _setup(cfg: TrainConfig) -> tuple[torch.device, UnitEncoder, torch.optim.Optimizer, np.random.Generator,
                                      torch.Generator]:
    if cfg.num_threads:
        torch.set_num_threads(int(cfg.num_threads))
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg).to(device)
    opt = adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return device, model, opt, np.random.default_rng(cfg.seed), torch.Generator().manual_seed(cfg.seed + 1)


def train(manifests: Manifest | Sequence[Manifest], cfg: TrainConfig, out_dir: str | Path, resume: bool = False,
          split: str = "train", progress: bool = True, stop_after_epoch: Optional[int] = None,
          init_state: Optional[dict[str, torch.Tensor]] = None, checkpoints: bool = True,
          untrained: bool = False) -> TrainResult:
    """Train an encoder; write ``checkpoint.pt`` (every epoch, unless ``checkpoints=False``),
    ``model.safetensors``/``.json``, ``loss.csv``, ``loss.png``, ``train_log.json`` in ``out_dir``.

    Args:
        manifests: one or more manifests; frames with anchors of ``split`` are used.
        cfg: the run's config. On resume only ``steps``, ``device``, ``num_threads`` may differ.
        resume: continue from ``out_dir/checkpoint.pt``. The learning-rate schedule and the weight average
            follow the config's total length, so a run stopped (``stop_after_epoch``, or killed) and resumed
            with the same config is bit-identical to an uninterrupted one; resuming with more ``steps``
            stretches the remaining cosine schedule to the new end.
        stop_after_epoch: stop after this many checkpoint intervals of ``steps_per_epoch`` steps (a
            time-boxed part of the run; ``resume`` continues it).
        checkpoints: write ``checkpoint.pt`` every interval (``False``: none, for a short run that is
            never resumed, such as a cross-scene variant; the weights are the same either way, and an older
            ``checkpoint.pt`` in ``out_dir``, which would no longer match its model, is removed).
        untrained: take no step: save the start (the seeded weights, or ``init_state``) as the model, with its
            log and no checkpoint (the real recipe's windows when its frame network alone is the embedding).
    Returns:
        :class:`TrainResult` (model in eval mode, per-step history, paths, config, log).
    Raises:
        OffroadError: no usable frames, resume without or with an incompatible checkpoint.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OffroadError(f"{out}: field '--out': exists and is not a folder")
    checkpoints = checkpoints and not untrained
    if resume and not checkpoints:
        raise OffroadError(f"{out}: cannot resume a run trained without checkpoints")
    device, model, opt, rng, gen = _setup(cfg)
    data = prepare(manifests, split, device)
    data.use_scaled_frames(cfg)
    if init_state is not None:  # e.g. offroadlib.method.pretrain's encoder instead of the seeded random start
        model.load_state_dict(init_state)
    ema = ema_copy(model) if cfg.ema > 0 else None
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
        try:  # keys added since, nested ones too (augment's), take their defaults
            stored = type(cfg).from_dict(ck["config"]).to_dict()
        except OffroadError:
            stored = ck["config"]
        old = {k: v for k, v in {**type(cfg)().to_dict(), **stored}.items() if k not in RESUMABLE_CHANGES}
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
    if not checkpoints:
        ck_path.unlink(missing_ok=True)
    t_run = time.perf_counter()
    spe = cfg.steps_per_epoch
    start_step = step
    end_step = step if untrained else cfg.steps if stop_after_epoch is None else \
        max(step, min(cfg.steps, int(stop_after_epoch) * spe))
    while step < end_step:  # one checkpoint interval ("epoch") per pass; the last one may be shorter
        epoch = step // spe
        model.train()
        t_ep = time.perf_counter()
        bar = tqdm(range(min(spe - step % spe, end_step - step)), desc=f"epoch {epoch + 1}/{cfg.epochs}",
                   disable=not progress, leave=False, file=sys.stderr)
        for _ in bar:
            for g in opt.param_groups:
                g["lr"] = lr_at(cfg, step)
            x, ids = step_inputs(data, cfg, rng, gen, device)
            loss = _loss(model, x, ids, cfg, device)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema is not None:
                ema_update(ema, model, ema_momentum(cfg.ema, step))
            step += 1
            history.append({"step": step, "epoch": epoch + 1, "loss": float(loss.detach()),
                            "lr": float(opt.param_groups[0]["lr"])})
            bar.set_postfix(loss=f"{history[-1]['loss']:.4f}")
        epoch_s.append(time.perf_counter() - t_ep)
        if checkpoints:
            save_checkpoint(ck_path, {
                "model": model.state_dict(), "optimizer": opt.state_dict(), "rng": rng_state(rng, gen),
                **({"ema": ema.state_dict()} if ema is not None else {}),
                "epoch": epoch + 1, "step": step, "history": history, "epoch_s": epoch_s, "config": cfg.to_dict(),
                "manifest_hashes": data.manifest_hashes, "git_commit": git_commit()})
    total = time.perf_counter() - t_run
    if ema is not None:  # the averaged weights are the run's model
        model = ema
    model.eval()
    paths = {**({"checkpoint": ck_path} if checkpoints else {}), "loss_csv": out / "loss.csv",
             "log": out / "train_log.json"}
    first = manifests if isinstance(manifests, Manifest) else list(manifests)[0]
    paths["model"], paths["model_json"] = save_model(out, model, cfg.to_dict(), {  # image_width: what fg_size is of
        "manifest_hashes": data.manifest_hashes, "git_commit": git_commit(), "frames": data.frames,
        "image_width": int(first.calibration.width)})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["step", "epoch", "loss", "lr"], lineterminator="\n")
    w.writeheader()
    w.writerows(history)
    write_text(paths["loss_csv"], buf.getvalue())
    if history:
        from ..plots import loss_figure, write_figure

        loss = [h["loss"] for h in history]
        paths["loss_png"] = write_figure(loss_figure({"loss": loss}, smooth=min(20, len(loss)), pyplot=False),
                                         out / "loss.png", dpi=100)
    patches = cfg.batch_size * (2 + cfg.n_neg)
    steps_here = step - start_step
    log = {"total_s": total, "epoch_s": epoch_s, "resumed_from_epoch": start_epoch if resume else None,
           "queries_per_s": cfg.batch_size * steps_here / total if total > 0 else None,
           "samples_per_s": patches * steps_here / total if total > 0 else None,
           "device": str(device), "torch_threads": torch.get_num_threads(), "n_frames": len(data.frames),
           "n_anchors": len(data.table), "skipped_frames": len(data.table.skipped_frames), "notes": data.notes,
           "final_loss": history[-1]["loss"] if history else None, "config": cfg.to_dict(),
           "git_commit": git_commit(), "manifest_hashes": data.manifest_hashes}
    write_json(paths["log"], log)
    return TrainResult(model, history, paths, cfg, log)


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
        x, ids = step_inputs(data, cfg, rng, gen, device, t)
        t0 = time.perf_counter()
        loss = _loss(model, x, ids, cfg, device)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        t["forward_backward_s"] += sync(device) - t0
    per = {k: v / steps for k, v in t.items()}
    per["step_s"] = sum(per.values())
    per["samples_per_s"] = cfg.batch_size * (2 + cfg.n_neg) / per["step_s"]
    per["device"] = str(device)
    return per
