"""LabelMe JSON -> anchors: rectangles, clicks (``point``) and regions (``polygon``, ``circle``, ``mask``).

A LabelMe file describes one image: ``imagePath``, ``imageWidth``, ``imageHeight`` and ``shapes``,
each ``{label, points, shape_type}``. ``rectangle``: two opposite corners -> ``[x, y, w, h]``.
``point``: one click -> a ``box_size`` square centred on it (shifted inward at the border), the
way the authors annotate. ``polygon`` (LabelMe's default shape) and ``circle`` (centre and a point
on the rim, as a 32-gon) mark one terrain region: the import places boxes inside it
(:mod:`offroadlib.data.adapters._regions`); so does a ``mask`` (LabelMe 5's brush and AI-mask tools: a
base64 PNG of its box). Lines and line strips mark no region: they are skipped and reported, the rest of
the file is imported.

Examples:
    >>> import json, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.json"
    >>> _ = p.write_text(json.dumps({"imagePath": "a.png", "imageWidth": 64, "imageHeight": 48, "shapes": [
    ...     {"label": "grass", "points": [[30, 20], [10, 4]], "shape_type": "rectangle"}]}))
    >>> r = read_labelme(p)[0]
    >>> r.image, r.label, r.box, r.size
    ('a.png', 'grass', (10.0, 4.0, 20.0, 16.0), (64, 48))
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ...errors import fail
from ...io import read_json
from ._anchors import BoxRecord, mask_record, point_box, polygon_record
from ._regions import ellipse_polygon

__all__ = ["read_labelme", "read_labelme_input"]


def _num_pairs(pts, file: Path, rec: str) -> list[tuple[float, float]]:
    try:
        out = [(float(p[0]), float(p[1])) for p in pts]
        if any(len(p) != 2 for p in pts):
            raise ValueError
        return out
    except (TypeError, ValueError, IndexError):
        raise fail(f"'points' must be a list of [x, y] numbers, got {pts!r}"[:200], file, rec, "points") from None


def read_labelme(path: str | Path, box_size: Optional[float] = None) -> list[BoxRecord]:
    """Box records of one LabelMe JSON file.

    Args:
        path: the ``.json`` file.
        box_size: side of the box around a ``point`` shape (default: 32 px per 640 px of width).
    Raises:
        OffroadError: malformed JSON, missing ``imagePath``/``shapes``, bad points, unsupported
            polygons of fewer than 3 points; each naming the file, the shape and the field.
    """
    from ._anchors import default_box_size

    path = Path(path)
    d = read_json(path)
    if not isinstance(d, dict):
        raise fail("a LabelMe file is a JSON object", path)
    img = d.get("imagePath")
    if not isinstance(img, str) or not img:
        raise fail("missing or empty 'imagePath'", path, None, "imagePath")
    shapes = d.get("shapes")
    if not isinstance(shapes, list):
        raise fail("'shapes' must be a list", path, None, "shapes")
    size = None
    if d.get("imageWidth") is not None or d.get("imageHeight") is not None:
        try:
            size = (int(d["imageWidth"]), int(d["imageHeight"]))
        except (KeyError, TypeError, ValueError):
            raise fail("'imageWidth' and 'imageHeight' must both be integers", path, None, "imageWidth") from None
    out: list[BoxRecord] = []
    for i, s in enumerate(shapes):
        rec = f"image '{img}', shapes[{i}]"
        if not isinstance(s, dict):
            raise fail("a shape must be an object", path, rec)
        label = s.get("label")
        if not isinstance(label, str) or not label.strip():
            raise fail("missing or empty 'label'", path, rec, "label")
        kind = s.get("shape_type") or "polygon"
        if not isinstance(kind, str):
            raise fail(f"'shape_type' must be a string, got {kind!r}", path, rec, "shape_type")
        pts = _num_pairs(s.get("points"), path, rec)
        if kind == "mask":
            out.append(_mask_shape(s, pts, img, label.strip(), size, path, rec))
            continue
        if kind in ("polygon", "circle"):
            if kind == "circle":
                if len(pts) != 2:
                    raise fail(f"a circle has 2 points (centre, rim), got {len(pts)}", path, rec, "points")
                (cx, cy), (px, py) = pts
                rad = float(np.hypot(px - cx, py - cy))
                poly = ellipse_polygon(cx, cy, rad, rad)
            else:
                if len(pts) < 3:
                    raise fail(f"a polygon needs at least 3 points, got {len(pts)}", path, rec, "points")
                poly = np.asarray(pts, np.float64)
            out.append(polygon_record(img, label.strip(), poly, path, rec, "points", size, "imagePath"))
            continue
        if kind == "rectangle":
            if len(pts) != 2:
                raise fail(f"a rectangle has 2 corner points, got {len(pts)}", path, rec, "points")
            (x0, y0), (x1, y1) = pts
            box = (min(x0, x1), min(y0, y1), abs(x1 - x0), abs(y1 - y0))
        elif kind == "point":
            if len(pts) != 1:
                raise fail(f"a point has 1 point, got {len(pts)}", path, rec, "points")
            if size is None:
                raise fail("point shapes need 'imageWidth'/'imageHeight' (to fit the box)", path, rec, "imageWidth")
            side = box_size or default_box_size(size[0])
            box = point_box(pts[0][0], pts[0][1], side, *size)
        else:
            out.append(BoxRecord(img, label.strip(), (0.0, 0.0, 1.0, 1.0), path, rec, "shape_type", size, "imagePath",
                                 kind=f"unsupported:{kind}"))
            continue
        out.append(BoxRecord(img, label.strip(), box, path, rec, "points", size, "imagePath",
                             kind="point" if kind == "point" else "rectangle",
                             points=np.asarray(pts, np.float64) if kind == "point" else None))
    return out


def _mask_shape(s: dict, pts: list, img: str, label: str, size, path: Path, rec: str) -> BoxRecord:
    """LabelMe's ``mask`` shape (5.x, its AI-mask tool too): ``points`` = the box's top-left and bottom-right
    pixels, ``mask`` = a base64 PNG of that box (non-zero = set)."""
    import base64
    import binascii
    import io

    from PIL import Image, UnidentifiedImageError

    if len(pts) != 2:
        raise fail(f"a mask has 2 corner points, got {len(pts)}", path, rec, "points")
    try:
        with Image.open(io.BytesIO(base64.b64decode(s.get("mask") or "", validate=True))) as im:
            bits = np.asarray(im.convert("L")) > 0
    except (binascii.Error, ValueError, OSError, UnidentifiedImageError):
        raise fail("'mask' must be a base64-encoded PNG", path, rec, "mask") from None
    x0, y0 = (int(np.floor(min(a, b))) for a, b in zip(*pts))  # LabelMe truncates the corner to whole pixels
    return mask_record(img, label, x0, y0, bits, path, rec, "mask", size, "imagePath")


def read_labelme_input(path: str | Path, box_size: Optional[float] = None) -> list[BoxRecord]:
    """Records of a LabelMe file, or of every ``*.json`` in a folder (sorted)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.rglob("*.json"))
        if not files:
            raise fail("no LabelMe .json files in the folder", path)
        return [r for f in files for r in read_labelme(f, box_size)]
    return read_labelme(path, box_size)
