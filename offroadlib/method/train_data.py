"""Training data of the patch encoder: the annotated frames loaded once (:class:`TrainData`,
:func:`prepare`) and one step's batch drawn from them (:func:`step_inputs`: sample, compose,
augment; ``(B * (2 + n), C, S, S)``). The loop itself is :mod:`offroadlib.method.train`'s.
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np
import torch

from ..config import TrainConfig
from ..data.manifest import Manifest
from ..errors import OffroadError
from ..io import sha256_file
from .augment import apply_params, draw_params
from .patches import ScaledFrames, compose, to_image_tensor
from .sampling import AnchorTable

__all__ = ["TrainData", "prepare", "step_inputs", "sync"]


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
        """Pre-resize the frames once for ``cfg``'s window sides (:class:`~offroadlib.method.patches.ScaledFrames`)
        when ``cfg.fast_crop`` and they fit in ``max_bytes``; else windows are bilinear-sampled per step."""
        sides = [cfg.fg_size] + ([cfg.fg_size * cfg.bg_scale] if cfg.bg_scale is not None else [])
        self.scaled = None
        if cfg.fast_crop and ScaledFrames.fits(self.images, sides, cfg.input_size, max_bytes):
            self.scaled = ScaledFrames(self.images, sides, cfg.input_size, max_bytes)
        elif cfg.fast_crop:
            self.notes.append("pre-scaled frames would not fit in memory; cropping by bilinear sampling")
        return self.scaled is not None



def sync(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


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


def step_inputs(data: TrainData, cfg: TrainConfig, rng: np.random.Generator, gen: torch.Generator,
                 device: torch.device, timing: Optional[dict] = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Draw, compose and augment one batch: ``(B * (2 + n), C, S, S)``, and per sample ``(B * (2 + n), 2)``
    [frame, group] ids (a group is one (frame, label) of the anchor table)."""
    t0 = time.perf_counter()
    d = data.table.draw(cfg.batch_size, cfg.n_neg, cfg.jitter, rng)
    centers = torch.from_numpy(d.centers.reshape(-1, 2)).to(device)
    idx = torch.from_numpy(d.frame.reshape(-1)).to(device)
    if data.scaled is not None:
        x = data.scaled.compose(centers, idx, cfg.fg_size, cfg.bg_scale)
    else:
        x = compose(data.images, centers, idx, cfg.fg_size, cfg.bg_scale, cfg.input_size)
    t1 = sync(device)
    if cfg.augment is not None:
        x = apply_params(x, draw_params(x.shape[0], cfg.augment, gen), cfg.augment_impl)
    t2 = sync(device)
    if timing is not None:
        timing["sample_s"] += t1 - t0
        timing["augment_s"] += t2 - t1
    return x, torch.from_numpy(np.stack([d.frame.reshape(-1), d.group.reshape(-1)], 1)).to(device)
