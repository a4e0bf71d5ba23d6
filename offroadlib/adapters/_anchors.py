"""Shared anchor-import plumbing: box records -> per-frame anchors -> a new manifest, atomically.

Every reader (LabelMe, COCO, CVAT) yields :class:`BoxRecord` s: the tool's image name, the label
text, an ``[x, y, w, h]`` box in pixels and where it came from (file, record, field) for errors.
:func:`attach_anchors` matches image names to frames, checks boxes against the image (a box may
overhang by at most ``tol`` = 0.5 px, which is clipped: tools round corners; more is an error),
turns label texts into per-frame integer ids (sorted label names -> 0, 1, ...: ids mean nothing
across frames) and writes the new manifest with one atomic write (nothing half-written).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional

import numpy as np

from ..errors import fail
from ..io import write_json
from ..manifest import Anchor, Frame, Manifest, save_manifest

__all__ = ["BoxRecord", "point_box", "frame_index", "attach_anchors", "default_box_size", "check_out_path"]

TOL = 0.5


@dataclass
class BoxRecord:
    image: str                       # image name as the tool stores it
    label: str                       # label text
    box: tuple[float, float, float, float]  # [x, y, w, h] pixels
    file: Path                       # annotation file
    record: str                      # e.g. "image 'a.png', shape 3"
    field: str                       # e.g. "points"
    size: Optional[tuple[int, int]] = None  # (W, H) the tool recorded, if any
    image_field: str = "image"       # the field naming the image in the tool's format


def default_box_size(width: int) -> int:
    """Anchor box side: 32 px at 640 px wide, scaled to the image width (authors: 64 px at 1920).

    >>> default_box_size(640), default_box_size(688), default_box_size(1920)
    (32, 34, 96)
    """
    return max(1, int(round(32 * width / 640)))


def point_box(x: float, y: float, side: float, w: int, h: int) -> tuple[float, float, float, float]:
    """A ``side`` x ``side`` box centred on a click, shifted inward to fit a ``w`` x ``h`` image.

    >>> point_box(2, 50, 10, 100, 60)
    (0.0, 45.0, 10.0, 10.0)
    """
    side = float(min(side, w, h))
    x0 = float(np.clip(x - side / 2, 0, w - side))
    y0 = float(np.clip(y - side / 2, 0, h - side))
    return (x0, y0, side, side)


def frame_index(m: Manifest) -> dict[str, list[Frame]]:
    """``{key: frames}`` for keys: image base name, image stem, frame id."""
    idx: dict[str, list[Frame]] = {}
    for f in m.frames:
        name = Path(f.image).name
        for k in {name, Path(name).stem, f.id}:
            idx.setdefault(k, []).append(f)
    return idx


def _match(m: Manifest, idx: dict[str, list[Frame]], r: BoxRecord) -> Frame:
    name = r.image.replace("\\", "/")
    base = name.rsplit("/", 1)[-1]
    cands = idx.get(base) or idx.get(Path(base).stem) or []
    if len(cands) > 1:  # same base name in several folders: use the tool's path as a suffix
        cands = [f for f in cands if f.image.endswith(name.lstrip("./"))] or cands
    if not cands:
        raise fail(f"image '{r.image}' is not a frame of {m.path} (matched by file name, stem or frame id)",
                   r.file, r.record, r.image_field)
    if len(cands) > 1:
        raise fail(f"image '{r.image}' matches several frames ({', '.join(f.id for f in cands[:5])})",
                   r.file, r.record, r.image_field)
    return cands[0]


def attach_anchors(m: Manifest, records: Iterable[BoxRecord], out: str | Path,
                   tol: float = TOL) -> Manifest:
    """Replace the anchors of every annotated frame by the imported boxes and save to ``out``.

    Args:
        m: the loaded manifest.
        records: boxes from an annotation tool.
        out: new manifest path (same folder as ``m``: its paths are relative to that folder).
    Returns:
        The new manifest (saved atomically); ``<out stem>.anchor_labels.json`` beside it maps
        each frame id to its label names (index = anchor label id).
    Raises:
        OffroadError: unknown image names, size mismatch, boxes outside the image, no boxes.
    """
    out = check_out_path(m, out)
    W, H = m.calibration.image_size
    idx = frame_index(m)
    per: dict[str, list[tuple[str, tuple]]] = {}
    for r in records:
        f = _match(m, idx, r)
        if r.size is not None and tuple(r.size) != (W, H):
            raise fail(f"the tool says the image is {r.size[0]}x{r.size[1]}, the manifest says {W}x{H}",
                       r.file, r.record, "width/height")
        x, y, w, h = (float(v) for v in r.box)
        if not np.all(np.isfinite([x, y, w, h])) or w <= 0 or h <= 0:
            raise fail(f"box [x, y, w, h] = {[x, y, w, h]} needs finite values and positive size", r.file, r.record, r.field)
        if x < -tol or y < -tol or x + w > W + tol or y + h > H + tol:
            raise fail(f"box [x, y, w, h] = {[round(v, 2) for v in (x, y, w, h)]} leaves the {W}x{H} image",
                       r.file, r.record, r.field)
        x0, y0 = max(x, 0.0), max(y, 0.0)
        x1, y1 = min(x + w, float(W)), min(y + h, float(H))
        if x1 - x0 <= 0 or y1 - y0 <= 0:
            raise fail("box has no area inside the image", r.file, r.record, r.field)
        per.setdefault(f.id, []).append((str(r.label), (x0, y0, x1 - x0, y1 - y0)))
    if not per:
        raise fail("the annotation input holds no boxes", None, None, "--input")
    new = m.model_copy(deep=True)
    names: dict[str, list[str]] = {}
    for f in new.frames:
        if f.id in per:
            labels = [lab for lab, _ in per[f.id]]
            uniq, inv = np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
            f.anchors = [Anchor(box=b, label=int(i)) for (_, b), i in zip(per[f.id], inv)]
            names[f.id] = uniq.tolist()
    save_manifest(new, out)
    write_json(out.with_name(out.stem + ".anchor_labels.json"), names)
    return new


def check_out_path(m: Manifest, out: str | Path) -> Path:
    """``out`` as a path in ``m``'s folder (manifest paths are relative to it), else an error."""
    out = Path(out)
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise fail("the output manifest must be a .yaml file", out, None, "--out")
    if out.absolute().parent.resolve() != m.root:
        raise fail(f"the output manifest must lie in the manifest's folder {m.root} (its paths are relative to it)",
                   out, None, "--out")
    return out


def rel_to(path: Path, root: Path) -> str:
    return Path(os.path.relpath(path, root)).as_posix()
