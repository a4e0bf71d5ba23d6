"""Patch geometry: vectorised crop-and-resize and foreground/background composition (paper III-B2).

A sample is a foreground patch (the clip, side ``fg_size`` pixels) plus a background patch centred on
it with side ``bg_scale * fg_size`` (the paper's BG192/BG256/BG320 are 3x, 4x, 5x the 64 px clip at
1920 px wide), both resized to ``out_size`` and concatenated on channels: ``(N, 6, S, S)``. Without a
background (``bg_scale=None``) the sample is the foreground alone, ``(N, 3, S, S)``.

Implementation choice: one ``torch.nn.functional.grid_sample`` call per source image gathers every
patch of that image at once (the sampling grids of all its patches are stacked into one tall grid
``(1, n*S, S, 2)``), with ``padding_mode="reflection"``: windows that leave the image are mirrored at
the border (the same as reflect-padding the image first), never shifted and never a crash; unlike
``F.pad(mode="reflect")`` this works for windows larger than the image too. The loop runs over source
images (a handful per training step, one per frame in sliding-window segmentation), never over
patches; expanding ``images[batch_idx]`` to one copy per patch would cost ``N * H * W`` memory.
Sampling is bilinear at the output pixel centres, so a patch of side ``S`` at ``out_size=S`` on
integer-aligned centres reproduces the image pixels exactly (a tested property). Downsampling the
background (e.g. 128 px to 64) is plain bilinear, without an anti-aliasing prefilter: cheap, and the
same at training and inference.

Pixel convention (docs/CONVENTIONS.md): the centre of pixel column i, row j is (u, v) = (i, j); a
box ``[x, y, w, h]`` covering columns x..x+w-1 has its centre at ``(x + (w - 1) / 2, y + (h - 1) / 2)``.
"""
from __future__ import annotations

from typing import Optional, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F

from ..checks import check_shape
from ..errors import OffroadError

__all__ = ["box_centers", "patch_grid", "crop_and_resize", "compose", "to_image_tensor", "image_key", "ScaledFrames"]

Images = Union[torch.Tensor, Sequence[torch.Tensor]]


def box_centers(boxes: np.ndarray) -> np.ndarray:
    """Centres ``(N, 2)`` float32 ``[x, y]`` of boxes ``(N, 4)`` ``[x, y, w, h]`` (pixel-centre convention).

    Examples:
        >>> box_centers(np.array([[0, 0, 32, 32]])).tolist()
        [[15.5, 15.5]]
    """
    boxes = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    return np.stack([boxes[:, 0] + (boxes[:, 2] - 1) / 2, boxes[:, 1] + (boxes[:, 3] - 1) / 2], axis=1)


def image_key(image: np.ndarray) -> tuple:
    """A cheap identity of an image array (object, buffer, shape, a strided sample of its pixels): embed functions
    keep one image's tensor or feature map while the same image comes back."""
    return (id(image), image.__array_interface__["data"][0], image.shape,
            hash(np.ascontiguousarray(image[::23, ::19]).tobytes()))


def to_image_tensor(image: np.ndarray | torch.Tensor, device: torch.device | str | None = None) -> torch.Tensor:
    """An ``(H, W, 3)`` uint8 array or ``(3, H, W)`` tensor as a ``(3, H, W)`` float32 tensor in [0, 1]."""
    if isinstance(image, torch.Tensor):
        check_shape(image, (3, "H", "W"), "image")
        t = image.float() / 255.0 if image.dtype == torch.uint8 else image.float()
    else:
        a = np.asarray(image)
        check_shape(a, ("H", "W", 3), "image")
        t = torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1))).float()
        if a.dtype == np.uint8:
            t = t / 255.0
    return t.to(device) if device is not None else t


def patch_grid(centers: torch.Tensor, size: float, out_size: int, height: int, width: int) -> torch.Tensor:
    """Normalised ``grid_sample`` grids ``(N, S, S, 2)`` for square windows of side ``size`` px.

    Output pixel j of a window centred at u0 samples ``u = u0 - size/2 + (j + 0.5) * size / S``;
    with ``align_corners=False`` pixel u maps to ``(2u + 1) / W - 1``.
    """
    s = int(out_size)
    steps = (torch.arange(s, device=centers.device, dtype=torch.float32) + 0.5) * (size / s) - size / 2.0  # (S,)
    u = centers[:, 0:1].float() + steps[None]  # (N, S) columns
    v = centers[:, 1:2].float() + steps[None]  # (N, S) rows
    gx = (2.0 * u + 1.0) / width - 1.0
    gy = (2.0 * v + 1.0) / height - 1.0
    n = centers.shape[0]
    return torch.stack([gx[:, None, :].expand(n, s, s), gy[:, :, None].expand(n, s, s)], dim=-1)


def _as_list(images: Images) -> list[torch.Tensor]:
    if isinstance(images, torch.Tensor):
        check_shape(images, ("B", 3, "H", "W"), "images")
        return list(images.unbind(0)) if images.shape[0] else []
    out = list(images)
    for i, im in enumerate(out):
        check_shape(im, (3, "H", "W"), f"images[{i}]")
    return out


def crop_and_resize(images: Images, centers: torch.Tensor, batch_idx: torch.Tensor, size: float,
                    out_size: int) -> torch.Tensor:
    """Square windows of side ``size`` px centred at ``centers``, resized to ``out_size``: ``(N, 3, S, S)``.

    Args:
        images: ``(B, 3, H, W)`` float tensor, or a list of ``(3, H, W)`` tensors (sizes may differ).
        centers: ``(N, 2)`` float ``[x, y]`` pixels.
        batch_idx: ``(N,)`` long, which image each window comes from.
        size: window side in source pixels (> 0).
        out_size: output side S.
    Raises:
        OffroadError: non-positive sizes or an index outside the batch.
    """
    ims = _as_list(images)
    centers = torch.as_tensor(centers)
    batch_idx = torch.as_tensor(batch_idx, dtype=torch.long)
    check_shape(centers, ("N", 2), "centers")
    check_shape(batch_idx, (centers.shape[0],), "batch_idx")
    if not size > 0 or int(out_size) < 1:
        raise OffroadError(f"crop size must be > 0 and out_size >= 1, got size={size}, out_size={out_size}")
    n, s = centers.shape[0], int(out_size)
    dev = ims[0].device if ims else centers.device
    dtype = ims[0].dtype if ims else torch.float32
    out = torch.empty((n, 3, s, s), device=dev, dtype=dtype)
    if n == 0:
        return out
    if int(batch_idx.min()) < 0 or int(batch_idx.max()) >= len(ims):
        raise OffroadError(f"batch_idx must lie in [0, {len(ims)}), got range "
                           f"[{int(batch_idx.min())}, {int(batch_idx.max())}]")
    centers = centers.to(dev, torch.float32)
    batch_idx = batch_idx.to(dev)
    for b in torch.unique(batch_idx).tolist():  # loop over source images, never over patches
        sel = (batch_idx == b).nonzero(as_tuple=True)[0]
        im = ims[b]
        grid = patch_grid(centers[sel], float(size), s, im.shape[1], im.shape[2])  # (n_b, S, S, 2)
        tall = grid.reshape(1, -1, s, 2).to(im.dtype)  # (1, n_b * S, S, 2)
        res = F.grid_sample(im[None], tall, mode="bilinear", padding_mode="reflection", align_corners=False)
        out[sel] = res.reshape(3, sel.numel(), s, s).transpose(0, 1)
    return out


def compose(images: Images, centers: torch.Tensor, batch_idx: torch.Tensor, fg_size: float,
            bg_scale: Optional[float], out_size: int) -> torch.Tensor:
    """Foreground (+ background) samples ``(N, 6, S, S)`` (or ``(N, 3, S, S)`` when ``bg_scale`` is None).

    Channels 0-2: the clip of side ``fg_size``; channels 3-5: the window of side ``bg_scale * fg_size``
    with the same centre. Both resized to ``out_size``; windows leaving the image are mirrored.

    Args:
        images: ``(B, 3, H, W)`` float in [0, 1] (or a list of ``(3, H, W)``).
        centers: ``(N, 2)`` float ``[x, y]`` pixels.
        batch_idx: ``(N,)`` long.
        fg_size: foreground side in pixels.
        bg_scale: background side / foreground side (>= 1), or None for no background.
        out_size: S.
    Raises:
        OffroadError: ``bg_scale < 1`` or non-positive sizes.

    Examples:
        >>> img = torch.rand(1, 3, 40, 50, generator=torch.Generator().manual_seed(0))
        >>> x = compose(img, torch.tensor([[2.0, 3.0], [25.0, 20.0]]), torch.tensor([0, 0]), 8, 4.0, 16)
        >>> tuple(x.shape)
        (2, 6, 16, 16)
        >>> tuple(compose(img, torch.zeros(0, 2), torch.zeros(0, dtype=torch.long), 8, None, 16).shape)
        (0, 3, 16, 16)
    """
    if bg_scale is not None and not bg_scale >= 1.0:
        raise OffroadError(f"bg_scale must be >= 1 (background at least as large as the clip) or None, got {bg_scale}")
    fg = crop_and_resize(images, centers, batch_idx, fg_size, out_size)
    if bg_scale is None:
        return fg
    bg = crop_and_resize(images, centers, batch_idx, fg_size * float(bg_scale), out_size)
    return torch.cat([fg, bg], dim=1)


class ScaledFrames:
    """Frames resampled once per window side, so that windows are cut by indexing, not by bilinear sampling.

    Training draws hundreds of windows per step from the same few frames, at two fixed sides (clip and
    background). Resampling every window with ``grid_sample`` costs a bilinear interpolation per output
    pixel per step; resampling each frame once and then gathering ``S x S`` blocks costs a copy.

    For a side ``size`` and output ``S`` (scale ``r = S / size``) each frame is mirrored at its border
    (edge pixel repeated: what ``grid_sample``'s reflection padding does) by ``pad = ceil(size) + 1``
    pixels and resized with ``F.interpolate(scale_factor=r, mode="bilinear", align_corners=False)``,
    whose output pixel ``i`` samples the padded frame at ``(i + 0.5) / r - 0.5``. The window centred at
    ``u0`` then starts at resized pixel ``r * (u0 + pad + 0.5) - S / 2``, rounded to an integer: the
    window's centre moves by at most half a resized pixel (``size / (2 S)`` source pixels, e.g. 0.25 px
    for a 32 px clip at ``S`` 64, 1 px for its 128 px background) and its pixels are those that
    :func:`crop_and_resize` gives at the moved centre (tested). Centres more than ``size / 2`` outside
    the frame are clamped to that distance. The resized frames are stored ``(F, 3, H', W')``; a strided
    view of all their ``S x S`` windows (``Tensor.unfold``, no copy) is indexed once per call.

    Args:
        images: ``(F, 3, H, W)`` float tensor or a list of ``(3, H, W)`` (sizes may differ).
        sizes: window sides (source pixels) to prepare.
        out_size: ``S``.
        max_bytes: refuse (``OffroadError``) when the resized frames would take more memory; callers then
            use :func:`compose` (see :meth:`fits`).

    Examples:
        >>> img = torch.rand(2, 3, 40, 50, generator=torch.Generator().manual_seed(0))
        >>> sf = ScaledFrames(img, [8.0, 32.0], 16)
        >>> c, b = torch.tensor([[10.5, 20.5], [2.5, 30.5]]), torch.tensor([0, 1])  # on the resized grids
        >>> torch.allclose(sf.compose(c, b, 8.0, 4.0), compose(img, c, b, 8.0, 4.0, 16), atol=1e-5)
        True
    """

    def __init__(self, images: Images, sizes: Sequence[float], out_size: int, max_bytes: int = 2 ** 31) -> None:
        ims = _as_list(images)
        if not ims:
            raise OffroadError("ScaledFrames needs at least one image")
        self.out_size = int(out_size)
        if self.out_size < 1 or any(not float(s) > 0 for s in sizes):
            raise OffroadError(f"window sides must be > 0 and out_size >= 1, got {list(sizes)}, {out_size}")
        need = self.bytes_needed([tuple(im.shape[1:]) for im in ims], sizes, self.out_size,
                                 ims[0].element_size())
        if need > max_bytes:
            raise OffroadError(f"pre-scaled frames would take {need / 2 ** 30:.1f} GiB (limit "
                               f"{max_bytes / 2 ** 30:.1f} GiB); use compose()")
        self.sizes: dict[float, tuple[torch.Tensor, torch.Tensor, int]] = {}
        for s in {float(x) for x in sizes}:
            self.sizes[s] = self._prepare(ims, s)

    @staticmethod
    def pad(size: float) -> int:
        """Mirrored border (source pixels) added around each frame for windows of side ``size``."""
        return int(np.ceil(size)) + 1

    @staticmethod
    def bytes_needed(shapes: Sequence[tuple[int, int]], sizes: Sequence[float], out_size: int,
                     itemsize: int = 4) -> int:
        """Memory of the resized frames of ``shapes`` ``[(H, W), ...]`` at window ``sizes``."""
        hmax, wmax = max(h for h, _ in shapes), max(w for _, w in shapes)
        tot = 0
        for s in {float(x) for x in sizes}:
            r, pad = out_size / s, ScaledFrames.pad(s)
            tot += len(shapes) * int((hmax + 2 * pad) * r + 1) * int((wmax + 2 * pad) * r + 1) * 3 * itemsize
        return tot

    @classmethod
    def fits(cls, images: Images, sizes: Sequence[float], out_size: int, max_bytes: int = 2 ** 31) -> bool:
        """Whether :class:`ScaledFrames` of these frames stays under ``max_bytes``."""
        ims = _as_list(images)
        return bool(ims) and cls.bytes_needed([tuple(im.shape[1:]) for im in ims], sizes, out_size,
                                              ims[0].element_size()) <= max_bytes

    def _prepare(self, ims: list[torch.Tensor], size: float) -> tuple[torch.Tensor, torch.Tensor, int]:
        s, r = self.out_size, self.out_size / size
        pad = self.pad(size)
        planes, lims = [], []
        for im in ims:
            h, w = im.shape[1:]
            # symmetric mirror (edge repeated), any pad width: numpy builds the index map
            iy = torch.from_numpy(np.pad(np.arange(h), pad, mode="symmetric")).to(im.device)
            ix = torch.from_numpy(np.pad(np.arange(w), pad, mode="symmetric")).to(im.device)
            padded = im[:, iy][:, :, ix]
            res = F.interpolate(padded[None], scale_factor=r, mode="bilinear", align_corners=False,
                                recompute_scale_factor=False)[0]  # (3, H', W')
            planes.append(res)
            lims.append((res.shape[1] - s, res.shape[2] - s))
        hh, ww = max(p.shape[1] for p in planes), max(p.shape[2] for p in planes)
        bank = torch.zeros((len(planes), 3, hh, ww), dtype=ims[0].dtype, device=ims[0].device)
        for i, p in enumerate(planes):  # one copy per frame at set-up
            bank[i, :, :p.shape[1], :p.shape[2]] = p
        # every S x S window as a strided view (no copy): (F, H'-S+1, W'-S+1, 3, S, S)
        windows = bank.unfold(2, s, 1).unfold(3, s, 1).permute(0, 2, 3, 1, 4, 5)
        return windows, torch.tensor(lims, dtype=torch.long, device=ims[0].device), pad

    def crop(self, centers: torch.Tensor, batch_idx: torch.Tensor, size: float) -> torch.Tensor:
        """Windows of side ``size`` (one of the prepared sides) at ``centers`` ``(N, 2)`` of frames
        ``batch_idx`` ``(N,)``: ``(N, 3, S, S)``."""
        key = float(size)
        if key not in self.sizes:
            raise OffroadError(f"window side {size} was not prepared (have {sorted(self.sizes)})")
        windows, lims, pad = self.sizes[key]
        s, r = self.out_size, self.out_size / key
        c = torch.as_tensor(centers, dtype=torch.float32).to(windows.device)
        b = torch.as_tensor(batch_idx, dtype=torch.long).to(windows.device)
        check_shape(c, ("N", 2), "centers")
        check_shape(b, (c.shape[0],), "batch_idx")
        if c.shape[0] and (int(b.min()) < 0 or int(b.max()) >= windows.shape[0]):
            raise OffroadError(f"batch_idx must lie in [0, {windows.shape[0]})")
        start = torch.round(r * (c + pad + 0.5) - s / 2.0).long()  # (N, 2) [x0, y0] in resized pixels
        lim = lims[b]  # (N, 2) [max y0, max x0]
        x0 = torch.minimum(start[:, 0].clamp(min=0), lim[:, 1])
        y0 = torch.minimum(start[:, 1].clamp(min=0), lim[:, 0])
        return windows[b, y0, x0]  # one gather of N blocks: (N, 3, S, S)

    def compose(self, centers: torch.Tensor, batch_idx: torch.Tensor, fg_size: float,
                bg_scale: Optional[float]) -> torch.Tensor:
        """:func:`compose` from the prepared sides: ``(N, 6, S, S)`` or ``(N, 3, S, S)``."""
        fg = self.crop(centers, batch_idx, fg_size)
        if bg_scale is None:
            return fg
        return torch.cat([fg, self.crop(centers, batch_idx, fg_size * float(bg_scale))], dim=1)
