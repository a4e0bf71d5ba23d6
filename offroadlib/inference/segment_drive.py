"""Segment a whole drive into files, streaming: a few frames in memory at a time, resumable.

Per frame ``F`` (file name = frame id, ``/`` -> ``__``) the output folder gets

- ``labels/F.png``: palette PNG, pixel value = cluster id, 255 = not segmented (outside the ROI),
  palette = the cluster colours (:func:`offroadlib.colors.cluster_palette`);
- ``scores/F.npz``: the confidence (cosine to the best centre) and the margin (best minus
  second-best cosine) of every ``stride x stride`` block of the ROI, ``confidence_blocks (nby, nbx)``
  and ``margin_blocks`` float16, with ``roi (x0, y0, x1, y1)``, ``stride`` and ``shape (H, W)``: a
  segmentation is constant on its blocks, so this is every pixel's value in 1/stride^2 of the
  space; :func:`read_scores` expands them to ``(H, W)`` maps (0 outside the ROI);
- ``overlay/F.jpg`` (or ``.png`` with ``overlay="png"``): the image with the cluster colours blended in
  (half and half) inside the ROI. JPEG by default: at 640x360 it encodes in 1.9 ms into 32 KB, a
  PNG (zlib level 1) in 37 ms into 286 KB (measured on this project's 2-core machine), which alone
  would cost the fast path most of its frame rate and 1.4 GB of disk per 5,000 frames;

and ``segmentation.json`` (settings, per-frame seconds, frames/s) and ``preview.gif`` (an animated
preview of the drive, :mod:`offroadlib.inference.preview`). Every file is written to a temporary name and
renamed (nothing half-written); ``labels/F.png`` is written last, so a frame counts as done
when it exists. A rerun with the same settings skips the frames done; with other settings (another
model, path, stride, ROI) it refuses rather than mixing two segmentations in one folder.

Threads: ``workers`` threads each read and segment a frame (``workers`` frames in flight), and one more
writes the finished frame while the next ones are computed; outputs are handed over in frame order. On
CPUs, :func:`offroadlib.device.configure_streaming` picks the workers and gives each few torch threads:
frame-level parallelism beats one frame split across the cores for a model this small (on this
project's 2 cores, 2 workers x 1 thread ran about 1.4x the rate of 1 worker, 300 frames back to back).
"""
from __future__ import annotations

import re
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from ..device import TRIM_EVERY, release_memory
from ..errors import fail
from ..io import read_json, write_json
from .drive_files import NOT_SEGMENTED, blend, frame_file, read_label_png, read_scores, write_frame, write_label_png  # noqa: F401

__all__ = ["select_frames", "frame_file", "write_label_png", "read_label_png", "read_scores", "blend", "DriveSegmentation",
           "segment_drive", "SETTINGS_KEYS"]

SETTINGS_KEYS = ("model", "centres_sha256", "path", "stride", "roi", "window", "k")


def select_frames(m, spec: Optional[str] = None) -> list:
    """Frames of manifest ``m`` chosen by ``spec``: None / ``all``; ``train`` / ``val`` / ``test`` (a split);
    a Python slice of the frame order (``0:100``, ``::10``, ``-50:``); or comma-separated frame ids.

    Examples:
        >>> from offroadlib.data.manifest import Manifest
        >>> from offroadlib.data.records import Calibration, Frame
        >>> m = Manifest(dataset="x", calibration=Calibration(image_size=(4, 4)),
        ...              frames=[Frame(id=str(i), image=f"{i}.png") for i in range(6)])
        >>> [f.id for f in select_frames(m, "::2")], [f.id for f in select_frames(m, "4,1")]
        (['0', '2', '4'], ['4', '1'])
    """
    frames = list(m.frames)
    if spec is None or spec.strip() in ("", "all"):
        return frames
    s = spec.strip()
    if s in ("train", "val", "test"):
        sel = [f for f in frames if f.split == s]
        if not sel:
            raise fail(f"no frame has split '{s}'", m._path, None, "--frames")
        return sel
    if re.fullmatch(r"-?\d*:-?\d*(:-?\d*)?", s):
        parts = [int(p) if p else None for p in s.split(":")]
        if len(parts) == 3 and parts[2] == 0:
            raise fail("a slice step cannot be 0", m._path, None, "--frames")
        sel = frames[slice(*parts)]
        if not sel:
            raise fail(f"the slice '{s}' selects none of the {len(frames)} frames", m._path, None, "--frames")
        return sel
    by_id = {f.id: f for f in frames}
    ids = [t.strip() for t in s.split(",") if t.strip()]
    missing = [i for i in ids if i not in by_id]
    if missing:
        raise fail(f"no frame with id {missing[:5]} (give all, train, test, a slice like 0:100, or frame ids)",
                   m._path, None, "--frames")
    return [by_id[i] for i in ids]


def _load(m, f) -> np.ndarray:
    """The frame's image: an 8-bit RGB PNG through :func:`offroadlib.io.read_png_fast` (kornia-rs, ~6x
    Pillow's PNG decoder, the same pixels), another upright 8-bit RGB file of the calibrated size straight
    through Pillow, anything else through :meth:`Manifest.load_image` (which turns it upright by its EXIF
    orientation, checks and converts it, or says what is wrong)."""
    from PIL import Image

    from ..io import read_png_fast
    from ..orientation import exif_orientation

    path = m.resolve(f.image)
    img = read_png_fast(path)
    if img is not None and img.shape[1::-1] == tuple(m.calibration.image_size):
        return img
    try:
        with Image.open(path) as im:
            if im.mode == "RGB" and im.size == tuple(m.calibration.image_size) and exif_orientation(im) == 1:
                return np.asarray(im)
    except Exception:  # noqa: BLE001  (unreadable here: load_image gives the proper error)
        pass
    return m.load_image(f)


@dataclass
class DriveSegmentation:
    """Result of :func:`segment_drive`: ``done`` (segmented now), ``skipped`` (already there), seconds, rates."""

    out: Path
    done: int = 0
    skipped: int = 0
    seconds: float = 0.0
    model_seconds: float = 0.0  # summed over the workers
    workers: int = 1
    frames: list = field(default_factory=list)
    preview: Optional[Path] = None

    @property
    def fps(self) -> float:
        return self.done / self.seconds if self.seconds > 0 and self.done else float("nan")


def _check_settings(out: Path, settings: dict) -> Optional[dict]:
    p = out / "segmentation.json"
    if not p.is_file():
        return None
    old = read_json(p)
    if not isinstance(old, dict) or not isinstance(old.get("settings"), dict):
        raise fail("not a segmentation folder's record (no 'settings')", p, None, "settings")
    for k in SETTINGS_KEYS:
        if old["settings"].get(k) != settings.get(k):
            raise fail(f"this folder holds a segmentation made with {k} = {old['settings'].get(k)!r}, not "
                       f"{settings.get(k)!r}: give another --out (or remove it)", p, None, f"settings.{k}")
    return old


def segment_drive(m, frames: Sequence, out: str | Path, segment_fn: Callable[[np.ndarray], Any],
                  settings: dict, palette: np.ndarray, progress: bool = True, preview: bool = True,
                  on_frame: Optional[Callable[[int], None]] = None, overlay: str = "jpg",
                  workers: int = 1) -> DriveSegmentation:
    """Segment ``frames`` of manifest ``m`` with ``segment_fn(image) -> Segmentation`` into ``out``.

    Args:
        settings: what the labels depend on (:data:`SETTINGS_KEYS`; checked against a previous run).
        palette: ``(K, 3)`` uint8 cluster colours.
        on_frame: called with the running count after each frame (benchmarks sample memory there).
        overlay: ``"jpg"`` or ``"png"`` (the overlay files' format).
        workers: frames read and segmented at once, each in its own thread (``segment_fn`` must be
            thread-safe, as :func:`~offroadlib.inference.dense.segment_fast` is); outputs stay in frame order.
    Returns:
        :class:`DriveSegmentation`.
    Raises:
        OffroadError: the folder holds a segmentation with other settings; unreadable frames.
    """
    from tqdm import tqdm

    out = Path(out)
    if overlay not in ("jpg", "png"):
        raise fail(f"overlay must be 'jpg' or 'png', got '{overlay}'", None, None, "--overlay")
    stems = [frame_file(f.id) for f in frames]
    if len(set(stems)) != len(stems):
        raise fail("two frame ids map to one output file name", m._path, None, "frames.id")
    old = _check_settings(out, settings)
    todo = [(f, s) for f, s in zip(frames, stems) if not (out / "labels" / f"{s}.png").is_file()]
    res = DriveSegmentation(out=out, skipped=len(frames) - len(todo))
    record = {"settings": settings, "manifest": str(m._path), "status": "running",
              "palette": np.asarray(palette).tolist(), "n_frames": len(frames),
              "frames": (old or {}).get("frames", {})}
    write_json(out / "segmentation.json", record)
    t0 = time.perf_counter()
    bar = tqdm(total=len(todo), unit="frame", desc="segment", disable=not progress, dynamic_ncols=True)

    def work(f):  # in a worker thread: read and segment one frame
        img = _load(m, f)
        t1 = time.perf_counter()
        seg = segment_fn(img)
        return img, seg, time.perf_counter() - t1

    workers = max(1, int(workers))
    res.workers = workers
    jobs = iter(todo)
    with ThreadPoolExecutor(workers) as pool, ThreadPoolExecutor(1) as writer:
        queue, pending = deque(), None

        def submit() -> None:
            job = next(jobs, None)
            if job is not None:
                queue.append((job, pool.submit(work, job[0])))

        for _ in range(workers):
            submit()
        while queue:  # in frame order; at most `workers` frames in flight and one being written
            (f, stem), fut = queue.popleft()
            img, seg, dt = fut.result()
            submit()
            res.model_seconds += dt
            if pending is not None:
                pending.result()
            pending = writer.submit(write_frame, out, stem, img, seg, palette, overlay)
            record["frames"][f.id] = {"seconds": round(seg.seconds, 4), "segmented": int(seg.valid.sum())}
            res.done += 1
            if res.done % TRIM_EVERY == 0:
                release_memory()  # free pages back to the system: RSS stays flat over long drives
            bar.update(1)
            if on_frame is not None:
                on_frame(res.done)
        if pending is not None:
            pending.result()
    bar.close()
    res.seconds = time.perf_counter() - t0
    res.frames = [f.id for f in frames]
    record.update(status="complete", seconds=res.seconds, frames_per_s=res.fps, done_now=res.done,
                  skipped=res.skipped, model_seconds=res.model_seconds, workers=res.workers)
    if preview:
        from .preview import write_preview

        res.preview = write_preview(out / "preview.gif", [out / "overlay" / f"{s}.{overlay}" for s in stems])
        record["preview"] = res.preview.name if res.preview else None
    write_json(out / "segmentation.json", record)
    return res
