"""Segment a whole drive into files, streaming: one frame in memory at a time, resumable.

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

Each frame is read in the calling thread and written one behind in a worker thread, so the model's pass
and the writing overlap. Reading ahead in a second thread was slower: on 2 cores it ran at 17.9
frames/s against 21.3 without it (640x360 PNG frames, fast path, 200 frames each, one session). The decoding competes with the model for the cores and the GIL, and the writing costs
about as much as the reading.
"""
from __future__ import annotations

import re
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from ..errors import fail
from ..io import atomic_path, read_json, write_json

__all__ = ["select_frames", "frame_file", "write_label_png", "read_label_png", "read_scores", "blend", "DriveSegmentation",
           "segment_drive", "SETTINGS_KEYS"]

SETTINGS_KEYS = ("model", "centres_sha256", "path", "stride", "roi", "window", "k")
NOT_SEGMENTED = 255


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


def frame_file(frame_id: str) -> str:
    """File stem of a frame's outputs (``/`` and ``\\`` -> ``__``)."""
    return frame_id.replace("/", "__").replace("\\", "__")


def write_label_png(path: str | Path, labels: np.ndarray, palette: np.ndarray) -> Path:
    """Atomically write labels ``(H, W)`` int (-1 = not segmented) as a palette PNG (value 255 = -1)."""
    from PIL import Image

    lab = np.asarray(labels)
    if lab.size and lab.max() >= NOT_SEGMENTED:
        raise fail(f"a palette PNG holds at most {NOT_SEGMENTED} clusters, got label {int(lab.max())}", path)
    img = Image.fromarray(np.where(lab < 0, NOT_SEGMENTED, lab).astype(np.uint8), mode="P")
    pal = np.zeros((256, 3), np.uint8)
    pal[:len(palette)] = palette
    img.putpalette(pal.ravel().tolist())
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG", compress_level=1)
    return Path(path)


def read_label_png(path: str | Path) -> np.ndarray:
    """Labels ``(H, W)`` int64 (-1 = not segmented) of a palette PNG from :func:`write_label_png`."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            if im.mode != "P":
                raise fail(f"not a palette label PNG (mode {im.mode}, expected P)", path)
            a = np.asarray(im).astype(np.int64)
    except (OSError, SyntaxError) as exc:
        raise fail(f"cannot read label PNG ({type(exc).__name__}: {exc})", path) from None
    a[a == NOT_SEGMENTED] = -1
    return a


def blend(image: np.ndarray, labels: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8: ``image`` with ``palette[labels]`` blended in half and half where ``labels >= 0``
    (only the rows that hold labels are touched).

    Examples:
        >>> blend(np.full((1, 2, 3), 100, np.uint8), np.array([[-1, 0]]), np.array([[200, 0, 0]], np.uint8))[0].tolist()
        [[100, 100, 100], [150, 50, 50]]
    """
    lab = np.asarray(labels)
    out = np.array(image, copy=True)
    rows = np.flatnonzero((lab >= 0).any(1))
    if rows.size:
        r0, r1 = rows[0], rows[-1] + 1
        sub, lb = out[r0:r1], lab[r0:r1]
        mix = (sub >> 1) + (np.asarray(palette, np.uint8)[np.maximum(lb, 0)] >> 1)
        out[r0:r1] = np.where((lb >= 0)[..., None], mix, sub)
    return out


def _write_overlay(path: Path, rgb: np.ndarray) -> None:
    from PIL import Image

    kw = {"format": "PNG", "compress_level": 1} if path.suffix == ".png" else {"format": "JPEG", "quality": 88}
    with atomic_path(path) as tmp:
        Image.fromarray(rgb).save(tmp, **kw)


def _load(m, f) -> np.ndarray:
    """The frame's image: an 8-bit RGB PNG through :func:`offroadlib.io.read_png_fast` (kornia-rs, ~6x
    Pillow's PNG decoder, the same pixels), another 8-bit RGB file of the calibrated size straight
    through Pillow, anything else through :meth:`Manifest.load_image` (which checks and converts it, or
    says what is wrong)."""
    from PIL import Image

    from ..io import read_png_fast

    path = m.resolve(f.image)
    img = read_png_fast(path)
    if img is not None and img.shape[1::-1] == tuple(m.calibration.image_size):
        return img
    try:
        with Image.open(path) as im:
            if im.mode == "RGB" and im.size == tuple(m.calibration.image_size):
                return np.asarray(im)
    except Exception:  # noqa: BLE001  (unreadable here: load_image gives the proper error)
        pass
    return m.load_image(f)


def _write_scores(path: Path, seg) -> None:
    x0, y0, x1, y1 = seg.roi
    s = int(seg.stride)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, confidence_blocks=seg.similarity[y0:y1:s, x0:x1:s].astype(np.float16),
                     margin_blocks=seg.margin[y0:y1:s, x0:x1:s].astype(np.float16),
                     roi=np.asarray(seg.roi, np.int32), stride=np.int32(s), shape=np.asarray(seg.labels.shape, np.int32))


def read_scores(path: str | Path) -> dict[str, np.ndarray]:
    """``{"confidence": (H, W), "margin": (H, W)}`` float32 (0 outside the ROI) from ``scores/F.npz``."""
    try:
        with np.load(path, allow_pickle=False) as z:
            blocks = {k: z[f"{k}_blocks"].astype(np.float32) for k in ("confidence", "margin")}
            (x0, y0, x1, y1), s, (h, w) = z["roi"].tolist(), int(z["stride"]), z["shape"].tolist()
    except (OSError, KeyError, ValueError) as exc:
        raise fail(f"not a scores file ({type(exc).__name__}: {exc})", path) from None
    out = {}
    for k, b in blocks.items():  # each block value fills its stride x stride block
        full = np.zeros((h, w), np.float32)
        full[y0:y1, x0:x1] = np.repeat(np.repeat(b, s, 0), s, 1)[:y1 - y0, :x1 - x0]
        out[k] = full
    return out


@dataclass
class DriveSegmentation:
    """Result of :func:`segment_drive`: ``done`` (segmented now), ``skipped`` (already there), seconds, rates."""

    out: Path
    done: int = 0
    skipped: int = 0
    seconds: float = 0.0
    model_seconds: float = 0.0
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
                  on_frame: Optional[Callable[[int], None]] = None, overlay: str = "jpg") -> DriveSegmentation:
    """Segment ``frames`` of manifest ``m`` with ``segment_fn(image) -> Segmentation`` into ``out``.

    Args:
        settings: what the labels depend on (:data:`SETTINGS_KEYS`; checked against a previous run).
        palette: ``(K, 3)`` uint8 cluster colours.
        on_frame: called with the running count after each frame (benchmarks sample memory there).
        overlay: ``"jpg"`` or ``"png"`` (the overlay files' format).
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
    with ThreadPoolExecutor(1) as writer:
        pending = None
        for f, stem in todo:  # one frame at a time, read here; the previous one is written meanwhile
            img = _load(m, f)
            t1 = time.perf_counter()
            seg = segment_fn(img)
            res.model_seconds += time.perf_counter() - t1
            if pending is not None:
                pending.result()  # at most one frame waits to be written: memory stays flat
            pending = writer.submit(_write_frame, out, stem, img, seg, palette, overlay)
            record["frames"][f.id] = {"seconds": round(seg.seconds, 4), "segmented": int(seg.valid.sum())}
            res.done += 1
            bar.update(1)
            if on_frame is not None:
                on_frame(res.done)
        if pending is not None:
            pending.result()
    bar.close()
    res.seconds = time.perf_counter() - t0
    res.frames = [f.id for f in frames]
    record.update(status="complete", seconds=res.seconds, frames_per_s=res.fps, done_now=res.done,
                  skipped=res.skipped, model_seconds=res.model_seconds)
    if preview:
        from .preview import write_preview

        res.preview = write_preview(out / "preview.gif", [out / "overlay" / f"{s}.{overlay}" for s in stems])
        record["preview"] = res.preview.name if res.preview else None
    write_json(out / "segmentation.json", record)
    return res


def _write_frame(out: Path, stem: str, img: np.ndarray, seg, palette: np.ndarray, overlay: str) -> None:
    _write_scores(out / "scores" / f"{stem}.npz", seg)
    _write_overlay(out / "overlay" / f"{stem}.{overlay}", blend(img, seg.labels, palette))
    write_label_png(out / "labels" / f"{stem}.png", seg.labels, palette)  # last: marks the frame done
