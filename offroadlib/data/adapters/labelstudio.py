"""Label Studio JSON -> anchors: the "JSON" export, a list of tasks, each ``{"data": {"image": URL}, "annotations":
[{"result": [...], "was_cancelled": false}, ...]}``.

Each result has a ``type`` and a ``value`` in percent of ``original_width`` / ``original_height``:
``rectanglelabels`` (``x, y, width, height``, ``rotation`` in degrees about its top-left corner: a rotated rectangle
is a region), ``keypointlabels`` (a click, boxed like LabelMe points), ``polygonlabels`` (``points``: a region) and
``ellipselabels`` (centre ``x, y``, ``radiusX, radiusY``, ``rotation``: a region). Regions get boxes placed inside
them (:mod:`offroadlib.data.adapters._regions`). ``brushlabels`` (Label Studio's own bit-packed run lengths) and
other types are skipped and reported: draw polygons, or export COCO. The first annotation of a task that was not
cancelled is read; model ``predictions`` are not (they are not the annotator's). The image is the URL's file name
(``/data/local-files/?d=dir/a.png``: the ``d`` path), Label Studio's upload prefix ``1a2b3c4d-`` is dropped when
matching frames (:mod:`offroadlib.data.adapters._anchors`).

Examples:
    >>> import json, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "ls.json"
    >>> _ = p.write_text(json.dumps([{"data": {"image": "/data/upload/1/1a2b3c4d-a.png"}, "annotations": [
    ...     {"result": [{"type": "rectanglelabels", "original_width": 200, "original_height": 100,
    ...                  "value": {"x": 10, "y": 20, "width": 5, "height": 10, "rectanglelabels": ["grass"]}}]}]}]))
    >>> r = read_labelstudio(p)[0]
    >>> r.image, r.label, r.box, r.size
    ('1a2b3c4d-a.png', 'grass', (20.0, 20.0, 10.0, 10.0), (200, 100))
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional
from urllib.parse import parse_qs, unquote, urlparse

import numpy as np

from ...errors import fail
from ...io import read_json
from ._anchors import BoxRecord, default_box_size, point_box, polygon_record
from ._regions import ellipse_polygon, rotate_about

__all__ = ["read_labelstudio"]

REGION_TYPES = ("rectanglelabels", "keypointlabels", "polygonlabels", "ellipselabels")


def _image_name(url: str) -> str:
    q = parse_qs(urlparse(url).query).get("d")
    return unquote(q[0] if q else urlparse(url).path).replace("\\", "/").rsplit("/", 1)[-1]


def _num(v: dict, key: str, path: Path, rec: str) -> float:
    try:
        x = float(v[key])
    except (KeyError, TypeError, ValueError):
        raise fail(f"value needs a number '{key}' (percent of the image), got {v.get(key)!r}", path, rec,
                   f"value.{key}") from None
    if not np.isfinite(x):
        raise fail(f"value '{key}' must be finite, got {x}", path, rec, f"value.{key}")
    return x


def _result(res: dict, name: str, path: Path, rec: str, box_size: Optional[float]) -> list[BoxRecord]:
    kind = res.get("type")
    v = res.get("value")
    if not isinstance(v, dict):
        raise fail("a result needs a 'value' object", path, rec, "value")
    if kind not in REGION_TYPES:
        return [BoxRecord(name, "?", (0.0, 0.0, 1.0, 1.0), path, rec, "type", None, "data.image",
                          kind=f"unsupported:{kind}")]
    labels = v.get(kind)
    if not isinstance(labels, list) or not labels or not isinstance(labels[0], str) or not labels[0].strip():
        raise fail(f"value needs a non-empty '{kind}' list of label names", path, rec, f"value.{kind}")
    label = labels[0].strip()
    try:
        W, H = int(res["original_width"]), int(res["original_height"])
        if W < 1 or H < 1:
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise fail("a result needs positive integers 'original_width' and 'original_height'", path, rec,
                   "original_width") from None
    sx, sy = W / 100.0, H / 100.0
    if kind == "polygonlabels":
        try:
            pts = np.asarray(v["points"], np.float64).reshape(-1, 2) * [sx, sy]
            if len(v["points"]) < 3 or not np.all(np.isfinite(pts)):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            raise fail("'points' must be >= 3 [x, y] pairs in percent", path, rec, "value.points") from None
        return [polygon_record(name, label, pts, path, rec, "value.points", (W, H), "data.image")]
    x, y = _num(v, "x", path, rec) * sx, _num(v, "y", path, rec) * sy
    rot = float(v.get("rotation") or 0.0)
    if kind == "keypointlabels":
        side = box_size or default_box_size(W)
        return [BoxRecord(name, label, point_box(x, y, side, W, H), path, rec, "value.x", (W, H), "data.image",
                          kind="point", points=np.asarray([x, y], np.float64))]
    if kind == "ellipselabels":
        rx, ry = _num(v, "radiusX", path, rec) * sx, _num(v, "radiusY", path, rec) * sy
        return [polygon_record(name, label, ellipse_polygon(x, y, rx, ry, rot), path, rec, "value.radiusX", (W, H),
                               "data.image")]
    w, h = _num(v, "width", path, rec) * sx, _num(v, "height", path, rec) * sy
    if rot % 360:  # a rotated rectangle: the region its corners enclose
        corners = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]])
        return [polygon_record(name, label, rotate_about(x, y, corners, rot), path, rec, "value.rotation", (W, H),
                               "data.image")]
    return [BoxRecord(name, label, (x, y, w, h), path, rec, "value.x/y/width/height", (W, H), "data.image")]


def read_labelstudio(path: str | Path, box_size: Optional[float] = None) -> list[BoxRecord]:
    """Box records of a Label Studio JSON export.

    Raises:
        OffroadError: not a list of tasks (a JSON-MIN or CSV export says so), a task without ``data.image``,
            results without a label, a value or the image size.
    """
    path = Path(path)
    tasks = read_json(path)
    if not isinstance(tasks, list) or not all(isinstance(t, dict) for t in tasks):
        raise fail("expected Label Studio's JSON export: a list of tasks", path)
    out: list[BoxRecord] = []
    for i, t in enumerate(tasks):
        rec = f"task {t.get('id', i)}"
        if "annotations" not in t and "data" not in t:
            raise fail("a task needs 'data' and 'annotations' (this looks like a JSON-MIN export: export 'JSON')",
                       path, rec)
        url = (t.get("data") or {}).get("image")
        if not isinstance(url, str) or not url:
            raise fail("a task needs 'data.image' (the image's URL)", path, rec, "data.image")
        name = _image_name(url)
        done = [a for a in t.get("annotations") or [] if isinstance(a, dict) and not a.get("was_cancelled")]
        if not done:
            continue
        results = done[0].get("result")
        if not isinstance(results, list):
            raise fail("an annotation needs a 'result' list", path, rec, "annotations[0].result")
        for j, res in enumerate(results):
            if not isinstance(res, dict):
                raise fail("a result must be an object", path, f"{rec}, result {j}")
            out += _result(res, name, path, f"{rec} ('{name}'), result {j} ({res.get('type')})", box_size)
    return out
