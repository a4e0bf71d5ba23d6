"""Training the whole-frame network (:class:`~.frame_net.FrameNet`) on the anchors.

Each step takes ``batch_frames`` random annotated frames, crops and mirrors each (:func:`augment_frames`, kornia's
crop-and-resize), reads the network's map at random points of every anchor box and takes the supervised contrastive
loss within each frame (:func:`offroadlib.method.losses.frame_supcon`), the mean over frames.
"""
from __future__ import annotations

import time
from typing import Any, Optional, Sequence

import kornia
import numpy as np
import torch
import torch.nn.functional as F

from ..config import FrameConfig
from ..errors import OffroadError
from ..superpixels import superpixels
from .frame_net import FrameNet, frame_input, sample_points
from .lite0 import load_imagenet
from .losses import frame_supcon

__all__ = ["crop_height", "augment_frames", "anchor_regions", "region_draw", "train_frame_net"]


def crop_height(cfg: FrameConfig, height: int, width: int) -> int:
    """Training crops' height for frames of ``height x width``: ``crop_width`` times the aspect, to a multiple
    of 16 (at least 32).

    Examples:
        >>> crop_height(FrameConfig(), 544, 1024)
        256
    """
    return max(32, int(round(cfg.crop_width * height / width / 16)) * 16)


def augment_frames(gen: torch.Generator, images: torch.Tensor, pts: Sequence[torch.Tensor], cfg: FrameConfig,
                   out_hw: tuple[int, int]) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
    """Random crops of ``crop_min``-1 of each frame's area (its aspect), resized to ``out_hw`` by kornia's
    crop-and-resize, mirrored with the config's probabilities; the points follow.

    Args:
        images: ``(B, 3, h, w)`` frames; pts: per frame ``(N_i, 2)`` ``[x, y]`` pixels of them.
    Returns:
        ``(B, 3, *out_hw)`` crops; per frame the points inside the crop ``(M_i, 2)`` in crop pixels and the mask
        ``(N_i,)`` of those kept.
    """
    b, (h, w), (oh, ow) = images.shape[0], images.shape[-2:], out_hw
    s = (cfg.crop_min + (1 - cfg.crop_min) * torch.rand(b, generator=gen)).sqrt()
    cw, ch = s * w, s * h
    x0, y0 = torch.rand(b, generator=gen) * (w - cw), torch.rand(b, generator=gen) * (h - ch)
    corners = torch.stack([torch.stack([x0, y0], 1), torch.stack([x0 + cw, y0], 1),
                           torch.stack([x0 + cw, y0 + ch], 1), torch.stack([x0, y0 + ch], 1)], 1)  # (B, 4, 2)
    out = kornia.geometry.transform.crop_and_resize(images, corners.to(images.device), (oh, ow))
    hf = torch.rand(b, generator=gen) < cfg.hflip
    vf = torch.rand(b, generator=gen) < cfg.vflip if cfg.vflip > 0 else torch.zeros(b, dtype=torch.bool)  # no draw
    out = torch.where(hf.to(out.device)[:, None, None, None], out.flip(-1), out)
    out = torch.where(vf.to(out.device)[:, None, None, None], out.flip(-2), out)
    kept, masks = [], []
    for i, p in enumerate(pts):  # one frame at a time: its points in one tensor operation
        q = torch.stack([(p[:, 0] - x0[i]) * ow / cw[i], (p[:, 1] - y0[i]) * oh / ch[i]], 1)
        q[:, 0] = torch.where(hf[i], ow - q[:, 0], q[:, 0])
        q[:, 1] = torch.where(vf[i], oh - q[:, 1], q[:, 1])
        m = (q[:, 0] > 0) & (q[:, 0] < ow) & (q[:, 1] > 0) & (q[:, 1] < oh)
        kept.append(q[m])
        masks.append(m)
    return out, kept, masks


def anchor_regions(image: torch.Tensor, boxes: torch.Tensor, labels: torch.Tensor, scale: float = 100.0
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each anchor's Felzenszwalb region in a pixel table that :func:`region_draw` samples: the region under the box
    centre, kept where every anchor centred in it has the anchor's label (a region under anchors of two labels is
    ambiguous and dropped). The regions are those of :func:`offroadlib.superpixels.superpixels`, as the refinement's.

    Args:
        image: ``(1, 3, h, w)`` in [0, 1]; boxes: ``(N, 4)`` ``[x, y, w, h]`` px of it; labels: ``(N,)``.
    Returns:
        ``order (h * w,)`` flat pixel indices grouped by region; per anchor ``start (N,)`` and ``count (N,)`` of
        its region's run in ``order`` (count 0: no usable region).
    """
    h, w = image.shape[-2:]
    rgb = (image[0].permute(1, 2, 0).clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()
    seg = torch.as_tensor(superpixels(rgb, "felzenszwalb", scale=scale)).reshape(-1)
    c = boxes[:, :2] + boxes[:, 2:] / 2
    cx, cy = c[:, 0].long().clamp(0, w - 1), c[:, 1].long().clamp(0, h - 1)
    reg = seg[cy * w + cx]
    pairs = torch.unique(torch.stack([reg, labels], 1), dim=0)  # (region, label) pairs under the anchors
    ambiguous = torch.bincount(pairs[:, 0], minlength=int(seg.max()) + 1) > 1
    counts = torch.bincount(seg, minlength=int(seg.max()) + 1)
    starts = torch.cumsum(counts, 0) - counts
    order = torch.argsort(seg, stable=True)
    return order, starts[reg], torch.where(ambiguous[reg], torch.zeros_like(reg), counts[reg])


def region_draw(gen: torch.Generator, table: tuple[torch.Tensor, torch.Tensor, torch.Tensor], width: int,
                boxes: torch.Tensor, k: int) -> torch.Tensor:
    """``k`` random pixels of each anchor's region (:func:`anchor_regions`; an anchor without one draws in the central
    half of its box instead): ``(N * k, 2)`` ``[x, y]`` pixel centres, anchor by anchor."""
    order, start, count = table
    u = torch.rand(len(start), k, generator=gen)
    idx = order[(start[:, None] + (u * count[:, None]).long().clamp(max=(count - 1).clamp(min=0)[:, None]))]
    reg = torch.stack([idx % width, idx // width], -1).float() + 0.5
    box = boxes[:, None, :2] + (torch.rand(len(start), k, 2, generator=gen) * 0.5 + 0.25) * boxes[:, None, 2:]
    return torch.where((count > 0)[:, None, None], reg, box).reshape(-1, 2)


def train_frame_net(items: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], cfg: Optional[FrameConfig] = None,
                    seed: int = 0, device: torch.device | str = "cpu", progress: bool = False, bf16: bool = False
                    ) -> tuple[FrameNet, dict[str, Any]]:
    """Train a :class:`FrameNet` on annotated frames.

    Args:
        items: per frame ``(image (H, W, 3) uint8, anchor boxes (N, 4) [x, y, w, h] px, labels (N,) int)``; frames
            may differ in size (each is resized to ``work_width``; crops take the first frame's aspect).
        cfg: the :class:`~offroadlib.config.FrameConfig`. bf16: the network's forward pass under bf16 autocast (its
            map is read in float32).
    Returns:
        ``(network in eval mode, log)``: each step ``batch_frames`` random frames, each cropped and mirrored
        (:func:`augment_frames`) and colour-jiggled (``jitter``); ``points`` random points in the central half of
        every anchor box, and ``region_points`` in its region (:func:`anchor_regions`), carry its label; the loss
        is the mean over frames of the supervised contrastive loss within the frame.
    Raises:
        OffroadError: no frame, or no frame with two labels.
    """
    cfg = cfg or FrameConfig()
    items = [it for it in items if len(np.unique(it[2])) >= 2]
    if not items:
        raise OffroadError("train_frame_net needs annotated frames with at least two anchor labels")
    dev = torch.device(device)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    images = [frame_input(img, cfg.work_width) for img, _, _ in items]
    size = images[0].shape[-2:]
    images = [x if x.shape[-2:] == size else F.interpolate(x, size=size, mode="bilinear", antialias=True)
              for x in images]  # one size for the batch (only frames of another aspect are resized again)
    sx = [(cfg.work_width / img.shape[1], size[0] / img.shape[0]) for img, _, _ in items]
    boxes = [torch.as_tensor(np.asarray(b, np.float32)) * torch.tensor([a, c, a, c]) for (_, b, _), (a, c) in
             zip(items, sx)]
    labels = [torch.as_tensor(np.asarray(lab, np.int64)) for _, _, lab in items]
    out_hw = (crop_height(cfg, *size), int(cfg.crop_width))
    regions = [anchor_regions(x, b, lab) for x, b, lab in zip(images, boxes, labels)] if cfg.region_points else None
    jiggle = kornia.augmentation.ColorJiggle(cfg.jitter, cfg.jitter, cfg.jitter, 0.0, p=0.8) if cfg.jitter else None
    net = FrameNet(cfg)
    weights = load_imagenet(net.lite) if hasattr(net, "lite") else None
    net = net.to(dev)
    back = [p for n, p in net.named_parameters() if n.startswith("lite.") and p.requires_grad]  # not frozen
    rest = [p for n, p in net.named_parameters() if not n.startswith("lite.")]
    groups = [{"params": rest}] + ([{"params": back, "lr": cfg.lr * cfg.backbone_lr}] if back else [])
    opt = torch.optim.Adam(groups, lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    history: list[float] = []
    t0 = time.perf_counter()
    net.train()
    from tqdm import tqdm

    for _ in tqdm(range(cfg.steps), desc="frame network", disable=not progress, leave=False):
        pick = torch.randperm(len(items), generator=gen)[:cfg.batch_frames].tolist()
        pts, labs = [], []
        for i in pick:  # cfg.points draws in the central half of each box
            u = torch.rand(len(boxes[i]), cfg.points, 2, generator=gen) * 0.5 + 0.25
            pts.append((boxes[i][:, None, :2] + u * boxes[i][:, None, 2:]).reshape(-1, 2))
            labs.append(labels[i].repeat_interleave(cfg.points))
            if regions is not None:
                pts[-1] = torch.cat([pts[-1], region_draw(gen, regions[i], size[1], boxes[i], cfg.region_points)])
                labs[-1] = torch.cat([labs[-1], labels[i].repeat_interleave(cfg.region_points)])
        x, kept, keep = augment_frames(gen, torch.cat([images[i] for i in pick]).to(dev), pts, cfg, out_hw)
        x = jiggle(x) if jiggle is not None else x  # kornia draws from torch's generator (seeded above)
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=bool(bf16)):
            fmap = net(x)
        fmap, losses = fmap.float(), []
        for j in range(len(pick)):  # the loss within each frame, then the mean over frames
            lab = labs[j][keep[j]].to(dev)
            if len(lab) > 1 and len(torch.unique(lab)) > 1:
                z = sample_points(fmap[j:j + 1], kept[j].to(dev), out_hw)
                losses.append(frame_supcon(z, lab, torch.zeros_like(lab), cfg.tau))
        if not losses:  # every crop missed its frame's anchors of two labels: nothing to learn from this step
            sched.step()
            continue
        loss = torch.stack(losses).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        history.append(float(loss.detach()))
    net.eval()
    secs = time.perf_counter() - t0
    return net, {"seconds": secs, "steps": int(cfg.steps), "frames": len(items), "bf16": bool(bf16),
                 "crops_per_s": cfg.steps * cfg.batch_frames / max(secs, 1e-9),
                 "loss_first": history[0] if history else None,
                 "loss_last": float(np.mean(history[-20:])) if history else None,
                 "macs_per_frame": net.macs(*size), "work_size": list(size), "crop_size": list(out_hw),
                 "region_anchors": None if regions is None else [int((r[2] > 0).sum()) for r in regions],
                 "backbone": cfg.backbone, "imagenet_sha256": weights, "history": history}
