"""CVAT "for images" XML -> anchors: ``<image name width height>`` elements holding
``<box label xtl ytl xbr ybr>``, single-click ``<points points="x,y">`` (boxed like LabelMe
points), and regions (boxes placed inside, as for LabelMe polygons): ``<polygon points="x,y;x,y;...">``,
``<ellipse cx cy rx ry rotation>`` and ``<mask rle left top width height>``. Shapes that mark no region
(polyline, cuboid, skeleton) are skipped and reported; image-level ``<tag>`` s ignored.

"CVAT for video" XML (a task annotated as a sequence) holds ``<track label>`` elements instead, each shape carrying
its ``frame`` number; the shapes the annotator drew (keyframes) are imported, CVAT's interpolated ones are not.
Frames match by name when the manifest was imported from the export's ``images/`` folder (``frame_000000.png``,
...), else by number: frame ``n`` is the manifest's ``n``-th frame, allowed only when the task and the manifest
have as many frames (CVAT sorts a task's images by name, as ``import folder`` does).

XML is parsed with ``defusedxml`` when installed (it is, as an nbconvert dependency), which
refuses entity declarations (billion laughs, external entities); without it, any document with a
DOCTYPE or ENTITY declaration is refused before parsing.

Examples:
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.xml"
    >>> _ = p.write_text('<annotations><image id="0" name="a.png" width="64" height="48">'
    ...                  '<box label="rock" xtl="1" ytl="2" xbr="11" ybr="22"/></image></annotations>')
    >>> r = read_cvat(p)[0]
    >>> r.image, r.label, r.box, r.size
    ('a.png', 'rock', (1.0, 2.0, 10.0, 20.0), (64, 48))
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

import numpy as np

from ...errors import fail
from ._anchors import BoxRecord, default_box_size, mask_record, point_box, polygon_record
from ._regions import ellipse_polygon, runs_to_mask

__all__ = ["read_cvat", "parse_xml"]

SHAPES_SKIPPED = ("polyline", "cuboid", "skeleton")


def parse_xml(path: Path):
    """Parse ``path`` safely and return the root element (errors name the file and line)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise fail("file not found", path) from None
    try:
        import defusedxml.ElementTree as ET
        from defusedxml import DefusedXmlException
    except ImportError:  # pragma: no cover - defusedxml ships with nbconvert
        import xml.etree.ElementTree as ET

        DefusedXmlException = ()
        if re.search(rb"<!\s*(DOCTYPE|ENTITY)", data, re.I):
            raise fail("DOCTYPE/ENTITY declarations are refused (entity expansion)", path) from None
    import xml.etree.ElementTree as std

    try:
        return ET.fromstring(data)
    except std.ParseError as exc:
        line = getattr(exc, "position", (None,))[0]
        raise fail(f"line {line}: malformed XML ({exc})", path) from None
    except DefusedXmlException as exc:
        raise fail(f"refused: {type(exc).__name__} (entity declarations are not allowed)", path) from None


def _float(el, key: str, path: Path, rec: str) -> float:
    try:
        return float(el.attrib[key])
    except KeyError:
        raise fail(f"missing attribute '{key}'", path, rec, key) from None
    except ValueError:
        raise fail(f"'{key}' = {el.attrib[key]!r} is not a number", path, rec, key) from None


def read_cvat(path: str | Path, box_size: Optional[float] = None) -> list[BoxRecord]:
    """Box records of a CVAT XML file: "CVAT for images 1.1" (``<image>`` elements) or "CVAT for video 1.1"
    (``<track>`` elements; see :func:`_track_records`).

    Raises:
        OffroadError: malformed XML, entity declarations, a root that is not ``<annotations>``, neither
            ``<image>`` nor ``<track>`` elements, images without ``name``, boxes with missing/non-numeric
            corners, polygons of < 3 points, track shapes without ``frame``.
    """
    path = Path(path)
    root = parse_xml(path)
    if root.tag != "annotations":
        raise fail(f"root element is <{root.tag}>, expected <annotations> (CVAT for images or video 1.1)", path)
    if root.find("image") is None and root.find("track") is not None:
        return _track_records(root, path, box_size)
    if root.find("image") is None:
        raise fail("no <image> (CVAT for images) or <track> (CVAT for video) elements: nothing was annotated", path)
    out: list[BoxRecord] = []
    for i, im in enumerate(root.iter("image")):
        name = im.attrib.get("name")
        if not name:
            raise fail("<image> without 'name'", path, f"image[{i}]", "name")
        size = None
        if "width" in im.attrib and "height" in im.attrib:
            size = (int(_float(im, "width", path, f"image '{name}'")), int(_float(im, "height", path, f"image '{name}'")))
        for j, el in enumerate(im):
            out += _shape_records(el, el.attrib.get("label", ""), name, size, path, f"image '{name}', <{el.tag}> {j}",
                                  box_size)
    return out


def _track_records(root, path: Path, box_size: Optional[float]) -> list[BoxRecord]:
    """A video task's tracks: every shape drawn by hand (``keyframe="1"``, ``outside="0"``; CVAT exports a single
    shape as a one-frame track). The boxes CVAT interpolated between keyframes are left out: they are the
    tool's guesses, not the annotator's. A shape on video frame ``f`` is named ``frame_%06d`` (the export's image
    names) and carries the task's frame number ``(f - start_frame) / step`` (:func:`_frame_range`), so an import
    without those names matches the manifest's frame of that index (``_anchors._match``); the frame size is the
    task's ``<original_size>``."""
    size, frames = None, None
    osz = root.find("meta//original_size")
    if osz is not None:
        try:
            size = (int(float(osz.findtext("width"))), int(float(osz.findtext("height"))))
        except (TypeError, ValueError):
            raise fail("<original_size> needs numeric <width> and <height>", path, "meta", "original_size") from None
    n = root.findtext("meta//size")
    if n is not None and n.strip().isdigit():
        frames = int(n)
    start, step = _frame_range(root, path)
    out: list[BoxRecord] = []
    for i, tr in enumerate(root.iter("track")):
        label = tr.attrib.get("label", "")
        for j, el in enumerate(tr):
            rec = f"track {tr.attrib.get('id', i)}, <{el.tag}> {j}"
            if el.attrib.get("outside", "0") == "1" or el.attrib.get("keyframe", "1") != "1":
                continue
            frame = int(_float(el, "frame", path, rec))
            if frame < start or (frame - start) % step:
                raise fail(f"frame {frame} is not one of the task's frames (start_frame {start}, step {step})",
                           path, rec, "frame")
            for r in _shape_records(el, label, f"frame_{frame:06d}", size, path, f"{rec}, frame {frame}", box_size):
                r.image_field, r.frame_number, r.task_frames = "frame", (frame - start) // step, frames
                out.append(r)
    return out


def _mask_record(el, label: str, name: str, size, path: Path, rec: str) -> BoxRecord:
    """A ``<mask rle left top width height>``: run lengths over its ``width x height`` box, row by row,
    alternating unset and set pixels, unset first (CVAT's own run-length code, not COCO's)."""
    left, top, w, h = (int(_float(el, k, path, rec)) for k in ("left", "top", "width", "height"))
    try:
        counts = np.asarray([int(t) for t in el.attrib["rle"].split(",") if t.strip()], np.int64)
    except (KeyError, ValueError):
        raise fail("'rle' must be comma-separated run lengths", path, rec, "rle") from None
    if w < 1 or h < 1 or (counts < 0).any() or counts.sum() != w * h:
        raise fail(f"'rle' covers {int(counts.sum())} pixels, its {w}x{h} box holds {w * h}", path, rec, "rle")
    return mask_record(name, label, left, top, runs_to_mask(counts, h, w), path, rec, "rle", size, "name")


def _frame_range(root, path: Path) -> tuple[int, int]:
    """A video task's (or job's) ``<start_frame>`` and ``<frame_filter>step=K</frame_filter>``: shapes carry the
    video's own frame numbers, so the task's ``n``-th frame is ``start + n * step`` (defaults 0 and 1)."""
    start, step = 0, 1
    s = root.findtext("meta//start_frame")
    if s is not None and s.strip():
        if not s.strip().isdigit():
            raise fail(f"<start_frame> must be a frame number, got {s!r}", path, "meta", "start_frame")
        start = int(s)
    f = root.findtext("meta//frame_filter")
    m = re.fullmatch(r"\s*step\s*=\s*(\d+)\s*", f or "")
    if f and f.strip():
        if not m or int(m.group(1)) < 1:
            raise fail(f"<frame_filter> must be 'step=K', got {f!r}", path, "meta", "frame_filter")
        step = int(m.group(1))
    return start, step


def _shape_records(el, label: str, name: str, size, path: Path, rec: str, box_size) -> list[BoxRecord]:
    """The records of one shape element (``box``, ``points``, ``polygon``; skipped kinds reported)."""
    if el.tag in ("tag",):
        return []
    label = label.strip()
    if el.tag in SHAPES_SKIPPED:
        return [BoxRecord(name, label or "?", (0.0, 0.0, 1.0, 1.0), path, rec, el.tag, size, "name",
                          kind=f"unsupported:{el.tag}")]
    if el.tag not in ("box", "points", "polygon", "mask", "ellipse"):
        return []  # unknown child elements (attributes, metadata) carry no box
    if not label:
        raise fail("missing or empty 'label'", path, rec, "label")
    if el.tag == "mask":
        return [_mask_record(el, label, name, size, path, rec)]
    if el.tag == "ellipse":  # centre, radii, rotation in degrees -> a 32-gon, as LabelMe circles
        cx, cy, rx, ry = (_float(el, k, path, rec) for k in ("cx", "cy", "rx", "ry"))
        v = ellipse_polygon(cx, cy, rx, ry, float(el.attrib.get("rotation", 0) or 0))
        return [polygon_record(name, label, v, path, rec, "cx/cy/rx/ry", size, "name")]
    if el.tag == "polygon":
        try:
            v = np.asarray([[float(t) for t in p.split(",")] for p in el.attrib["points"].split(";") if p], np.float64)
            if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
                raise ValueError
        except (KeyError, ValueError):
            raise fail(f"'points' must be 'x,y;x,y;x,y[;...]' (>= 3 points), got {el.attrib.get('points')!r}",
                       path, rec, "points") from None
        return [polygon_record(name, label, v, path, rec, "points", size, "name")]
    if el.tag == "box":
        x0, y0, x1, y1 = (_float(el, k, path, rec) for k in ("xtl", "ytl", "xbr", "ybr"))
        return [BoxRecord(name, label, (x0, y0, x1 - x0, y1 - y0), path, rec, "xtl/ytl/xbr/ybr", size, "name")]
    try:
        pts = [tuple(float(v) for v in p.split(",")) for p in el.attrib["points"].split(";") if p]
    except (KeyError, ValueError):
        raise fail("'points' must be 'x,y[;x,y...]'", path, rec, "points") from None
    if not pts or any(len(p) != 2 for p in pts):
        raise fail(f"'points' must be 'x,y[;x,y...]', got {el.attrib['points']!r}", path, rec, "points")
    if size is None:
        raise fail("points need the image's width/height to fit their boxes", path, rec, "width")
    side = box_size or default_box_size(size[0])
    return [BoxRecord(name, label, point_box(p[0], p[1], side, *size), path, f"{rec}, point {k}", "points", size,
                      "name", kind="point", points=np.asarray(p, np.float64)) for k, p in enumerate(pts)]
