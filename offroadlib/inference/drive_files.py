"""The files of a segmented drive, one set per frame (formats: :mod:`offroadlib.inference.segment_drive`).

Every file is written to a temporary name and renamed (:func:`offroadlib.io.atomic_path`); the label PNG
is written last, so a frame counts as done when it exists.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import fail
from ..io import atomic_path

__all__ = ["NOT_SEGMENTED", "frame_file", "write_label_png", "read_label_png", "blend", "read_scores", "write_frame"]

NOT_SEGMENTED = 255


def frame_file(frame_id: str) -> str:
    """File stem of a frame's outputs (``/`` and ``\\`` -> ``__``)."""
    return frame_id.replace("/", "__").replace("\\", "__")


def write_label_png(path: str | Path, labels: np.ndarray, palette: np.ndarray) -> Path:
    """Atomically write labels ``(H, W)`` int (-1 = not segmented) as a palette PNG (value 255 = -1)."""
    from PIL import Image

    lab = np.asarray(labels)
    if lab.size and lab.max() >= NOT_SEGMENTED:
        raise fail(f"a palette PNG holds at most {NOT_SEGMENTED} clusters, got label {int(lab.max())}", path)
    if lab.size and lab.min() < -1:
        raise fail(f"labels are cluster ids or -1 (not segmented), got {int(lab.min())}", path)
    img = Image.fromarray(lab.astype(np.uint8), mode="P")  # -1 wraps to 255 = NOT_SEGMENTED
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
        half = np.asarray(palette, np.uint8) >> 1
        mix = sub >> 1
        mix += half[np.maximum(lb, 0).astype(np.intp, copy=False)]
        if lb.min() < 0:
            np.copyto(mix, sub, where=(lb < 0)[..., None])
        out[r0:r1] = mix
    return out


def _write_overlay(path: Path, rgb: np.ndarray) -> None:
    from PIL import Image

    kw = {"format": "PNG", "compress_level": 1} if path.suffix == ".png" else {"format": "JPEG", "quality": 88}
    with atomic_path(path) as tmp:
        Image.fromarray(rgb).save(tmp, **kw)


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


def write_frame(out: Path, stem: str, img: np.ndarray, seg, palette: np.ndarray, overlay: str) -> None:
    _write_scores(out / "scores" / f"{stem}.npz", seg)
    _write_overlay(out / "overlay" / f"{stem}.{overlay}", blend(img, seg.labels, palette))
    write_label_png(out / "labels" / f"{stem}.png", seg.labels, palette)  # last: marks the frame done
