"""Fast dense segmentation (issue 7) and the fastest batched exact path, both giving a :class:`Segmentation`.

Fast path (:func:`segment_fast`): the ROI plus a ``margin`` of context (reflected at the image
border exactly as the teacher's windows are, about pixel edges) goes once through the
fully-convolutional :class:`~offroadlib.inference.dense_encoder.DenseStudent`; the embedding of every
stride-3 window is read from the stride-8 map by bilinear interpolation at the window's centre,
L2-normalised and labelled with the most similar K-means centre (argmax cosine), the same
centres and the same window/block geometry as :func:`offroadlib.inference.segment.segment_exact`. Its cost
depends on the ROI's area only: ~2 GMAC for 640x180 + margin, against ~10,000 windows x 27 MMAC
for the exact path.

Design decision: the student is distilled from the exact early-fusion teacher
(:mod:`offroadlib.inference.distill`): its targets are the teacher's embeddings at random window centres,
so the K-means centres fitted on the teacher's anchor embeddings stay valid for the student and
the student is scored both against the teacher's labels (agreement) and the ground truth (mIoU).
Early fusion cannot be made dense (the 6-channel first layer sees two differently resampled
windows; nothing after it is shared), so the student's own fusion is late (see
:mod:`offroadlib.inference.dense_encoder`).

The batched exact path and the frozen TorchScript copies are :mod:`offroadlib.inference.exact`'s.
"""
from __future__ import annotations

import functools
import time
import warnings
from typing import Optional

import numpy as np
import torch

from ..checks import check_shape
from .dense_encoder import MULTIPLE, DenseStudent, sample_map
from ..errors import fail
from ..method.patches import to_image_tensor
from .exact import autocast_ctx, image_key, exact_embed_fn, frozen
from .grid_scores import assign_grid, grid_cosines, top2
from .segment import Roi, Segmentation, resolve_roi, window_centers

__all__ = ["reflect_index", "region_input", "dense_map", "DenseEmbed", "dense_embed_fn", "frame_grid_cosines",
           "segment_fast", "attach_student", "segment_dense"]


def reflect_index(idx: np.ndarray, n: int) -> np.ndarray:
    """Indices reflected about the edges of ``[0, n)`` (-1 -> 0, n -> n - 1; grid_sample's reflection).

    Examples:
        >>> reflect_index(np.arange(-3, 7), 4).tolist()
        [2, 1, 0, 0, 1, 2, 3, 3, 2, 1]
    """
    j = np.mod(np.asarray(idx), 2 * n)
    return np.where(j >= n, 2 * n - 1 - j, j)


def _reflected_crop(image: np.ndarray, top: int, left: int, hp: int, wp: int) -> np.ndarray:
    """``image[rows, cols]`` for rows ``top .. top + hp`` and columns ``left .. left + wp`` reflected about the
    image edges as :func:`reflect_index` does: a slice plus ``np.pad(mode="symmetric")`` (one copy), or the
    index gather when a pad is wider than the part of the image it reflects. ``(hp, wp, C)`` contiguous."""
    h, w = image.shape[:2]
    r0, r1, c0, c1 = max(top, 0), min(top + hp, h), max(left, 0), min(left + wp, w)
    pads = ((r0 - top, top + hp - r1), (c0 - left, left + wp - c1))
    if r1 > r0 and c1 > c0 and max(pads[0]) <= r1 - r0 and max(pads[1]) <= c1 - c0:
        crop = image[r0:r1, c0:c1]
        if not any(pads[0] + pads[1]):
            return np.ascontiguousarray(crop)
        return np.pad(crop, pads + ((0, 0),) * (image.ndim - 2), mode="symmetric")
    rows = reflect_index(np.arange(top, top + hp), h)
    cols = reflect_index(np.arange(left, left + wp), w)
    return np.ascontiguousarray(image[rows[:, None], cols[None, :]])


def region_input(image: torch.Tensor | np.ndarray, box: tuple[int, int, int, int], margin: int,
                 device: torch.device | str | None = None) -> tuple[torch.Tensor, tuple[int, int]]:
    """The student's input for the pixel box ``(x0, y0, x1, y1)``: the box plus ``margin`` on every side
    (reflected outside the image), padded up to multiples of 16 on the right and bottom.

    Args:
        image: ``(3, H, W)`` float tensor in [0, 1], or an ``(H, W, 3)`` uint8 array (gathered as
            bytes first, then converted: cheaper, and the result is channels-last already).
        device: where a numpy image goes (default CPU).
    Returns:
        ``(1, 3, Hp, Wp)`` float32 and the image coordinates ``(ox, oy)`` of its pixel (0, 0).
    """
    x0, y0, x1, y1 = (int(v) for v in box)
    if isinstance(image, np.ndarray):
        check_shape(image, ("H", "W", 3), "image")
        h, w = image.shape[:2]
    else:
        check_shape(image, (3, "H", "W"), "image")
        h, w = image.shape[1:]
    hp = -(-(y1 - y0 + 2 * margin) // MULTIPLE) * MULTIPLE
    wp = -(-(x1 - x0 + 2 * margin) // MULTIPLE) * MULTIPLE
    top, left = y0 - margin, x0 - margin
    if isinstance(image, np.ndarray):
        a = torch.from_numpy(_reflected_crop(image, top, left, hp, wp)).to(device or "cpu")
        x = a.permute(2, 0, 1)[None].float()  # (1, 3, Hp, Wp), channels-last strides
        return (x / 255.0 if image.dtype == np.uint8 else x), (left, top)
    rows = reflect_index(np.arange(top, top + hp), h)
    cols = reflect_index(np.arange(left, left + wp), w)
    r, c = torch.from_numpy(rows).to(image.device), torch.from_numpy(cols).to(image.device)
    return image.index_select(1, r).index_select(2, c)[None], (x0 - margin, y0 - margin)


@torch.inference_mode()
def dense_map(student: DenseStudent, image: np.ndarray | torch.Tensor, box: tuple[int, int, int, int],
              bf16: bool = False, jit: bool = True) -> tuple[torch.Tensor, tuple[int, int], tuple[int, int]]:
    """Run the student once over ``box`` (+ margin): ``(map (1, D, h, w), origin (ox, oy), in_hw (Hp, Wp))``.

    ``jit``: run the :func:`frozen` TorchScript copy (same numbers to float rounding, ~2x faster on CPU).
    """
    dev = next(student.parameters()).device
    img = image if isinstance(image, np.ndarray) and image.dtype == np.uint8 else to_image_tensor(image, dev)
    x, origin = region_input(img, box, student.cfg.margin, dev)
    x = x.contiguous(memory_format=torch.channels_last)
    if student.training:
        student.eval()
    net = frozen(student, x, bf16) if jit else student
    with autocast_ctx(dev, bf16):
        fmap = net(x)
    return fmap.float(), origin, (x.shape[2], x.shape[3])


class DenseEmbed:
    """:data:`~offroadlib.inference.segment.EmbedFn` of a student: ``(image (H, W, 3), centers (N, 2)) -> (N, D)``.

    The map is computed over the union of ``roi`` and the centres' bounding box, once per image:
    later calls on the same image whose centres lie inside the computed region reuse it (so
    ``segment_exact(dense_embed_fn(s), ...)`` runs the student once per frame, whatever its batch).
    """

    def __init__(self, student: DenseStudent, roi: Roi = "bottom_half", bf16: bool = False, jit: bool = True,
                 frame=None) -> None:
        from ..method.frame_net import frame_embed

        self.student, self.roi, self.bf16, self.jit = student, roi, bool(bf16), bool(jit)
        self.frame = frame_embed(frame)
        self.fg_size = int(round(student.cfg.fg_size))
        self._key = None
        self._cache = None

    def _region(self, image: np.ndarray, centers: np.ndarray) -> tuple:
        h, w = image.shape[:2]
        key = image_key(image)
        if len(centers):
            lo, hi = np.floor(centers.min(0)).astype(int), np.ceil(centers.max(0)).astype(int) + 1
        else:
            lo, hi = np.array([0, 0]), np.array([1, 1])
        if self._key == key:
            bx = self._cache[3]
            if lo[0] >= bx[0] and lo[1] >= bx[1] and hi[0] <= bx[2] and hi[1] <= bx[3]:
                return self._cache
        r = resolve_roi(h, w, self.roi)
        box = (min(r[0], lo[0]), min(r[1], lo[1]), max(r[2], hi[0]), max(r[3], hi[1]))
        fmap, origin, in_hw = dense_map(self.student, image, box, self.bf16, self.jit)
        self._key, self._cache = key, (fmap, origin, in_hw, box)
        return self._cache

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        centers = np.asarray(centers, np.float32).reshape(-1, 2)
        from ..method.frame_net import with_frame

        def window() -> np.ndarray:
            fmap, (ox, oy), in_hw, _ = self._region(image, centers)
            uv = torch.from_numpy(centers - np.array([ox, oy], np.float32)).to(fmap.device)[None]
            with torch.inference_mode():
                return sample_map(fmap, uv, in_hw)[0].cpu().numpy().astype(np.float32, copy=False)

        return with_frame(self.frame, window, image, centers, self.student.dim)


def dense_embed_fn(student: DenseStudent, roi: Roi = "bottom_half", bf16: bool = False, jit: bool = True,
                   frame=None) -> DenseEmbed:
    """Wrap a student as an :data:`~offroadlib.inference.segment.EmbedFn` (anchors, centres, ``evaluate_*``);
    with the teacher's ``frame`` network, the pair of the student's window embedding and the frame's.

    Examples:
        >>> from offroadlib.inference.dense_encoder import DenseConfig
        >>> _ = torch.manual_seed(0)
        >>> fn = dense_embed_fn(DenseStudent(DenseConfig(dim=8, widths=(8, 8, 8, 8), fg_size=8)))
        >>> z = fn(np.zeros((40, 48, 3), np.uint8), np.array([[10.0, 30.0], [40.0, 22.0]]))
        >>> z.shape, fn.fg_size, bool(np.allclose(np.linalg.norm(z, axis=1), 1, atol=1e-5))
        ((2, 8), 8, True)
    """
    return DenseEmbed(student, roi, bf16, jit, frame)


@functools.lru_cache(maxsize=16)
def _grid(h: int, w: int, roi: Roi, stride: int, fg_size: int, border: str):
    """The :class:`~offroadlib.inference.segment.BlockGrid` of a frame size (one per drive: its pixel-to-window
    index is computed once, not per frame)."""
    return window_centers(h, w, roi, stride, fg_size, border)[1]


def frame_grid_cosines(frame, image: np.ndarray, xs: np.ndarray, ys: np.ndarray, centres: torch.Tensor
                       ) -> torch.Tensor:
    """Cosines ``(K, M)`` of the frame network's unit features at the grid ``ys x xs`` (image pixels, row-major)
    with ``centres (K, D2)`` (the frame part of unit pair centres). ``frame``: a ``FrameNet`` or ``FrameEmbed``."""
    from ..method.frame_net import frame_embed, sample_points

    fmap, size, s = frame_embed(frame).image_map(image)
    gy, gx = np.meshgrid(np.asarray(ys, np.float32), np.asarray(xs, np.float32), indexing="ij")
    pts = torch.from_numpy(np.stack([gx.ravel(), gy.ravel()], 1) * np.float32(s)).to(fmap.device)
    with torch.inference_mode():
        return centres.to(fmap.device) @ sample_points(fmap, pts, size).T


def segment_fast(student: Optional[DenseStudent], image: np.ndarray, centres: np.ndarray, roi: Roi = "bottom_half",
                 stride: int = 3, fg_size: Optional[int] = None, border: str = "clamp",
                 bf16: bool = False, jit: bool = True, frame=None) -> Segmentation:
    """Segment one image with one student pass over the ROI (same windows and blocks as ``segment_exact``).

    Args:
        student: a trained :class:`~offroadlib.inference.dense_encoder.DenseStudent` (any device); None for a
            ``frame`` that is the embedding alone (weight 1, :func:`~offroadlib.method.frame_net.frame_only`).
        image: ``(H, W, 3)`` uint8.
        centres: ``(K, D)`` cluster centres (the teacher's, for a distilled student).
        roi, stride, border: see :func:`offroadlib.inference.segment.window_centers`.
        fg_size: window side for border clamping (default the student's ``fg_size``; needed without one).
        bf16, jit: bf16 autocast of the student pass; its frozen TorchScript copy (:func:`frozen`).
        frame: the teacher's frame network (``FrameNet`` or ``FrameEmbed``, :mod:`offroadlib.method.frame_net`), for
            a teacher with one: each window's label is then the pair's (window cosine from the student's map and
            frame cosine, weighed), and ``centres`` are the pair's ``(K, D + frame dim)``.
    Returns:
        :class:`~offroadlib.inference.segment.Segmentation` (``n_windows`` = windows read from the map).
    """
    t0 = time.perf_counter()
    image = np.asarray(image)
    check_shape(image, ("H", "W", 3), "image")
    centres = np.asarray(centres, np.float32)
    from ..method.frame_net import frame_embed, frame_only, scale_parts

    frame = frame_embed(frame)
    if student is None and (frame is None or not frame_only(frame.net) or fg_size is None):
        raise fail("segment_fast needs a student, unless the frame network alone is the embedding (frame weight 1) "
                   "and fg_size is given")
    dim = centres.shape[-1] - frame.net.dim if student is None else student.dim
    check_shape(centres, ("K", dim + (0 if frame is None else frame.net.dim)), "centres")
    h, w = image.shape[:2]
    fg_size = int(round(student.cfg.fg_size)) if fg_size is None else int(fg_size)
    grid = _grid(h, w, roi if isinstance(roi, str) else tuple(int(v) for v in roi), int(stride), fg_size, border)
    m = grid.n_windows
    if m == 0:
        warnings.warn(f"no window of {fg_size} px fits the ROI {grid.roi} of a {w}x{h} image: nothing segmented",
                      RuntimeWarning, stacklevel=2)
        lab, sim, mar = np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)
    else:
        with torch.inference_mode():
            on = student is not None
            fmap, (ox, oy), in_hw = dense_map(student, image, grid.roi, bf16, jit) if on else (None, (0, 0), 0)
            c = torch.as_tensor(centres, device=fmap.device if on else "cpu")
            if frame is None:
                lab_t, sim_t, mar_t = assign_grid(fmap[0], grid.xs - ox, grid.ys - oy, in_hw, c)
            else:  # the pair: the window's and the frame's cosine to each unit centre's two parts, weighed
                c = torch.nn.functional.normalize(c.float(), dim=1)
                cos = fcos = frame_grid_cosines(frame, image, grid.xs, grid.ys, c[:, dim:])
                if on:  # (without a student, the frame network alone: the centres' window part is 0)
                    dots, norm = grid_cosines(fmap[0], grid.xs - ox, grid.ys - oy, in_hw, c[:, :dim])
                    if float(frame.net.cfg.weight) == 0.5:  # the sum first: the former pair's cosine bit for bit
                        cos = (dots / norm + fcos) / 2 ** 0.5
                    else:
                        cos = sum(scale_parts(dots / norm, fcos, frame.net.cfg.weight))
                lab_t, sim_t, mar_t = top2(cos, torch.ones(cos.shape[1], device=cos.device))
        lab, sim, mar = lab_t.cpu().numpy(), sim_t.cpu().numpy(), mar_t.cpu().numpy()
    return Segmentation(labels=grid.fill(lab, -1), similarity=grid.fill(sim, 0.0), margin=grid.fill(mar, 0.0),
                        valid=grid.fill(np.ones(m, bool), False), roi=grid.roi, stride=grid.stride, n_windows=m,
                        seconds=time.perf_counter() - t0)


def attach_student(model: torch.nn.Module, student: Optional[DenseStudent]) -> torch.nn.Module:
    """Attach a distilled ``student`` to its teacher ``model`` (None detaches): :func:`segment_dense` then
    takes the fast path for this model. Returns ``model``."""
    model.__dict__["_offroad_student"] = student
    return model


def segment_dense(model: torch.nn.Module, cfg, image: np.ndarray, centres: np.ndarray, roi: Roi = "bottom_half",
                  stride: int = 3, path: str = "fast", student: Optional[DenseStudent] = None,
                  **kw) -> Segmentation:
    """Segment with a teacher ``model`` (its ``TrainConfig`` ``cfg``): the fast path through its student
    (``student=`` or the one :func:`attach_student` attached), the exact batched path when
    ``path="exact"`` or when the model has no student (with a warning: distil one with
    :func:`offroadlib.inference.distill.train_student`); a model whose frame network alone is its embedding
    (:func:`~offroadlib.method.frame_net.frame_only`) takes the fast path without one."""
    if path not in ("fast", "exact"):
        raise fail(f"path must be 'fast' or 'exact', got '{path}'")
    student = student if student is not None else model.__dict__.get("_offroad_student")
    from ..method.frame_net import fast_path_ready, frame_of

    if path == "fast" and fast_path_ready(student, model):  # a student, or the frame network alone
        if student is None:
            kw.setdefault("fg_size", int(round(cfg.fg_size)))
        return segment_fast(student, image, centres, roi=roi, stride=stride, frame=frame_of(model), **kw)
    if path == "fast":
        warnings.warn("segment_dense: this model has no distilled student; using the exact batched path",
                      RuntimeWarning, stacklevel=2)
    from .segment import segment_exact

    return segment_exact(exact_embed_fn(model, cfg, bf16=kw.get("bf16", False)), image, centres, roi=roi,
                         stride=stride, batch=4096)
