"""Shared anchor-import plumbing: shape records -> per-frame anchors -> a new manifest, atomically.

Every reader (LabelMe, COCO, CVAT) yields :class:`BoxRecord` s: the tool's image name, the label
text, an ``[x, y, w, h]`` box in pixels (for a polygon its bounding box, with the vertices in
``points``), and where it came from (file, record, field) for errors and the summary.
:func:`import_records` matches image names to frames (by the frame's ``source``, the file it was
imported from, then by its image's file name, stem or frame id: an annotation made on the
original folder matches after ``import folder`` renamed the frames; Label Studio's upload prefix
``1a2b3c4d-`` is dropped when the full name matches nothing), turns polygons and masks into boxes
inside them (:mod:`offroadlib.data.adapters._regions`, the simulated annotator's purity rule), clips
shapes that run past the image edge and reports them, skips (and reports) shapes with nothing
inside the image, turns label texts into per-frame integer ids (sorted label names -> 0, 1, ...:
ids mean nothing across frames) and writes the new manifest with one atomic write (nothing
half-written), plus ``<out stem>.import_summary.json``: what was imported, clipped and skipped, and why.
Malformed files, unknown images and size mismatches are errors (one line naming file, record, field).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional

import numpy as np

from ...errors import fail
from ...io import write_json
from ..manifest import Manifest, save_manifest
from ..records import Anchor, Frame
from ._regions import MaskRegion

__all__ = ["BoxRecord", "ImportSummary", "point_box", "frame_index", "import_records", "attach_anchors",
           "default_box_size", "check_out_path", "mask_record", "polygon_record"]

TOL = 0.5
UPLOAD_PREFIX = re.compile(r"[0-9a-f]{8}-")  # the prefix Label Studio gives uploaded files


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
    kind: str = "rectangle"          # rectangle | point | polygon | mask
    points: Optional[np.ndarray] = None  # point: (1, 2) the click; polygon: (n, 2) vertices [x, y]
    region: Optional[object] = None  # mask: its _regions.MaskRegion
    frame_number: Optional[int] = None  # a video task's frame number (CVAT for video), matched by order
    task_frames: Optional[int] = None   # the number of frames of that task, if the tool says it


def polygon_record(image: str, label: str, vertices: np.ndarray, file: Path, record: str, field: str,
                   size: Optional[tuple[int, int]], image_field: str) -> BoxRecord:
    """The :class:`BoxRecord` of a drawn region given by its ``(n, 2)`` vertices ``[x, y]`` (its box: theirs)."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v.min(0), v.max(0)
    return BoxRecord(image, label, (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]), file, record, field, size, image_field,
                     kind="polygon", points=v)


def mask_record(image: str, label: str, x0: int, y0: int, mask: np.ndarray, file: Path, record: str, field: str,
                size: Optional[tuple[int, int]], image_field: str):
    """The :class:`BoxRecord` of a drawn mask ``(h, w)`` placed at
    ``(x0, y0)``, cut to its set pixels (its box is theirs). An empty mask is one error naming the record."""
    m = np.asarray(mask, bool)
    if m.ndim != 2 or not m.any():
        raise fail("the mask has no pixel set", file, record, field)
    rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    reg = MaskRegion(int(x0) + int(c0), int(y0) + int(r0), m[r0:r1, c0:c1])
    return BoxRecord(image, label, (float(reg.x0), float(reg.y0), float(c1 - c0), float(r1 - r0)), file, record,
                     field, size, image_field, kind="mask", region=reg)


def default_box_size(width: int) -> int:
    """Anchor box side: 32 px at 640 px wide, scaled to the image width (96 px at 1920).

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
    """``{key: frames}`` for keys: the source file's base name and stem (the original file a frame was
    imported from), the image's base name and stem, the frame id."""
    idx: dict[str, list[Frame]] = {}
    for f in m.frames:
        name = Path(f.image).name
        keys = {name, Path(name).stem, f.id}
        if f.source:
            src = Path(f.source.replace("\\", "/")).name
            keys |= {src, Path(src).stem}
        for k in keys:
            if f not in idx.setdefault(k, []):
                idx[k].append(f)
    return idx


def _match(m: Manifest, idx: dict[str, list[Frame]], r: BoxRecord) -> Frame:
    name = r.image.replace("\\", "/")
    base = name.rsplit("/", 1)[-1]
    def lookup(b: str) -> list[Frame]:
        return idx.get(b) or idx.get(Path(b).stem) or []

    cands = lookup(base)
    up = UPLOAD_PREFIX.match(base)
    if not cands and up:  # Label Studio renames an uploaded 'a.png' to '1a2b3c4d-a.png'
        cands = lookup(base[up.end():])
    if len(cands) > 1:  # same base name in several folders: use the tool's path as a suffix
        tail = name.lstrip("./")
        cands = [f for f in cands if (f.source or "").endswith(tail) or f.image.endswith(tail)] or cands
    if not cands and r.frame_number is not None:
        return _match_number(m, r)
    if not cands:
        raise fail(f"image '{r.image}' is not a frame of {m.path} (matched by file name, stem or frame id)",
                   r.file, r.record, r.image_field)
    if len(cands) > 1:
        raise fail(f"image '{r.image}' matches several frames ({', '.join(f.id for f in cands[:5])})",
                   r.file, r.record, r.image_field)
    return cands[0]


def _match_number(m: Manifest, r: BoxRecord) -> Frame:
    """Frame ``r.frame_number`` of a video task is the manifest's frame of that index, in manifest order."""
    n = len(m.frames)
    if r.task_frames is None or r.task_frames != n:
        told = f"{r.task_frames} frames" if r.task_frames is not None else "no frame count (<meta><task><size>)"
        raise fail(f"frame {r.frame_number} matches no frame name of {m.path}, and matching by number needs the task "
                   f"and the manifest to have as many frames (the task: {told}, the manifest: {n}); import the "
                   "export's images/ folder with 'import folder', or a folder of exactly the task's frames",
                   r.file, r.record, r.image_field)
    if not 0 <= r.frame_number < n:
        raise fail(f"frame {r.frame_number} is outside the task's {n} frames", r.file, r.record, r.image_field)
    return m.frames[r.frame_number]


@dataclass
class ImportSummary:
    """What an import did: ``boxes`` written, ``frames`` annotated, ``shapes`` per kind, ``polygon_boxes``
    placed inside polygons, and ``clipped`` / ``skipped`` lists of ``"file: record, field: why"`` lines."""

    shapes: dict
    boxes: int = 0
    frames: int = 0
    polygon_boxes: int = 0
    clipped: list = None
    skipped: list = None

    def lines(self, limit: int = 5) -> list[str]:
        kinds = ", ".join(f"{n} {k}{'s' if n != 1 else ''}" for k, n in sorted(self.shapes.items()))
        out = [f"imported {self.boxes} anchor boxes on {self.frames} frame(s) from {kinds or 'no shapes'}"
               + (f" ({self.polygon_boxes} boxes placed inside polygons)" if self.polygon_boxes else "")]
        for what, items in (("clipped at the image edge", self.clipped), ("skipped", self.skipped)):
            if items:
                out.append(f"{len(items)} shape(s) {what}:")
                out += [f"  {t}" for t in items[:limit]] + ([f"  ... {len(items) - limit} more"] if len(items) > limit else [])
        return out


def _loc(r: BoxRecord) -> str:
    return f"{r.file.name}: {r.record}, field '{r.field}'"


def import_records(m: Manifest, records: Iterable[BoxRecord], out: str | Path, tol: float = TOL,
                   box_size: Optional[int] = None, per_polygon: int = 4, purity: float = 0.9,
                   seed: int = 0) -> tuple[Manifest, ImportSummary]:
    """Replace the anchors of every annotated frame by the imported shapes and save to ``out``.

    Args:
        m: the loaded manifest.
        records: shapes from an annotation tool.
        out: new manifest path (same folder as ``m``: its paths are relative to that folder).
        tol: overhang (px) clipped silently (tools round corners); more is clipped and reported.
        box_size: box side inside polygons (default 32 px per 640 px of width).
        per_polygon, purity, seed: boxes wanted per polygon, the annotator's purity, the draw's seed.
    Returns:
        The new manifest (saved atomically; ``<out stem>.anchor_labels.json`` beside it maps each
        frame id to its label names, index = anchor label id) and the :class:`ImportSummary`
        (also written as ``<out stem>.import_summary.json``).
    Raises:
        OffroadError: unknown image names, size mismatch, non-finite or empty boxes, no box at all.
    """
    from ._regions import polygon_boxes, region_share_outside

    out = check_out_path(m, out)
    W, H = m.calibration.image_size
    side = int(box_size) if box_size else default_box_size(W)
    idx = frame_index(m)
    per: dict[str, list[tuple[str, tuple]]] = {}
    polys: dict[str, list[BoxRecord]] = {}
    summ = ImportSummary(shapes={}, clipped=[], skipped=[])
    for r in records:
        f = _match(m, idx, r)
        summ.shapes[r.kind] = summ.shapes.get(r.kind, 0) + 1
        if r.kind.startswith("unsupported"):
            summ.skipped.append(f"{_loc(r)}: shape type '{r.kind.split(':', 1)[-1]}' carries no terrain region "
                                "(rectangle, point, polygon, circle are imported)")
            continue
        if r.size is not None and tuple(r.size) != (W, H):
            raise fail(f"the tool says the image is {r.size[0]}x{r.size[1]}, the manifest says {W}x{H}",
                       r.file, r.record, "width/height")
        if r.kind in ("polygon", "mask"):
            reg = r.region if r.kind == "mask" else np.asarray(r.points, np.float64)
            if r.kind == "polygon" and not np.all(np.isfinite(reg)):
                raise fail("polygon vertices must be finite numbers", r.file, r.record, r.field)
            share = region_share_outside(reg, (W, H))
            if share >= 1.0 - 1e-9:
                summ.skipped.append(f"{_loc(r)}: {r.kind} lies outside the {W}x{H} image")
                continue
            if share > 0.01:
                summ.clipped.append(f"{_loc(r)}: {100 * share:.0f} % of the {r.kind} lies outside the {W}x{H} image")
            polys.setdefault(f.id, []).append((r, reg))
            continue
        if r.kind == "point" and r.points is not None:
            px, py = (float(v) for v in np.asarray(r.points, np.float64).reshape(-1)[:2])
            if not (0 <= px < W and 0 <= py < H):
                summ.skipped.append(f"{_loc(r)}: click ({px:g}, {py:g}) lies outside the {W}x{H} image")
                continue
        x, y, w, h = (float(v) for v in r.box)
        if not np.all(np.isfinite([x, y, w, h])) or w <= 0 or h <= 0:
            raise fail(f"box [x, y, w, h] = {[x, y, w, h]} needs finite values and positive size", r.file, r.record, r.field)
        x0, y0 = max(x, 0.0), max(y, 0.0)
        x1, y1 = min(x + w, float(W)), min(y + h, float(H))
        if x1 - x0 <= 0 or y1 - y0 <= 0:
            summ.skipped.append(f"{_loc(r)}: box {[round(v, 2) for v in (x, y, w, h)]} has no area inside "
                                f"the {W}x{H} image")
            continue
        if x < -tol or y < -tol or x + w > W + tol or y + h > H + tol:
            summ.clipped.append(f"{_loc(r)}: box {[round(v, 2) for v in (x, y, w, h)]} leaves the {W}x{H} image, "
                                f"clipped to {[round(v, 2) for v in (x0, y0, x1 - x0, y1 - y0)]}")
        per.setdefault(f.id, []).append((str(r.label), (x0, y0, x1 - x0, y1 - y0)))
    for fid, rs in polys.items():  # one rasterisation per annotated image
        boxes = polygon_boxes([reg for _, reg in rs], (W, H), side, per_polygon, purity, seed, key=fid)
        for (r, _), b in zip(rs, boxes):
            if not len(b):
                summ.skipped.append(f"{_loc(r)}: no {side} px box fits {100 * purity:.0f} % inside the {r.kind}")
            per.setdefault(fid, []).extend((str(r.label), tuple(float(v) for v in bb)) for bb in b.tolist())
            summ.polygon_boxes += len(b)
    if not any(per.values()):
        why = f" ({len(summ.skipped)} shape(s) skipped: {summ.skipped[0]})" if summ.skipped else ""
        raise fail("the annotation input holds no boxes inside the image" + why, None, None, "--input")
    new = m.model_copy(deep=True)
    names: dict[str, list[str]] = {}
    for f in new.frames:
        if per.get(f.id):
            labels = [lab for lab, _ in per[f.id]]
            uniq, inv = np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
            f.anchors = [Anchor(box=b, label=int(i)) for (_, b), i in zip(per[f.id], inv)]
            names[f.id] = uniq.tolist()
    summ.boxes, summ.frames = sum(len(v) for v in per.values()), sum(1 for v in per.values() if v)
    save_manifest(new, out)
    write_json(out.with_name(out.stem + ".anchor_labels.json"), names)
    write_json(out.with_name(out.stem + ".import_summary.json"), {
        "boxes": summ.boxes, "frames": summ.frames, "shapes": summ.shapes, "polygon_boxes": summ.polygon_boxes,
        "box_size": side, "per_polygon": per_polygon, "purity": purity, "seed": seed,
        "clipped": summ.clipped, "skipped": summ.skipped})
    return new, summ


def attach_anchors(m: Manifest, records: Iterable[BoxRecord], out: str | Path, tol: float = TOL, **kw) -> Manifest:
    """:func:`import_records` without the summary (returns the new manifest)."""
    return import_records(m, records, out, tol, **kw)[0]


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
