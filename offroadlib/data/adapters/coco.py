"""COCO JSON -> anchors: ``images`` (id, file_name, width, height), ``categories`` (id, name),
``annotations`` (image_id, category_id, ``bbox`` = ``[x, y, w, h]`` pixels, optional
``segmentation``). Label text = the category name. An annotation with a polygon ``segmentation``
(a list of ``[x0, y0, x1, y1, ...]`` rings) marks a terrain region: each ring becomes a polygon and
boxes are placed inside it (:mod:`offroadlib.data.adapters._regions`) instead of using the ``bbox``;
so does a run-length mask (``{"size": [h, w], "counts": ...}``, an uncompressed list or COCO's compressed
string, :func:`rle_string_counts`; checked against pycocotools in the tests).

Examples:
    >>> import json, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.json"
    >>> _ = p.write_text(json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": 64, "height": 48}],
    ...     "categories": [{"id": 7, "name": "dirt"}],
    ...     "annotations": [{"id": 1, "image_id": 1, "category_id": 7, "bbox": [1, 2, 30, 20]}]}))
    >>> r = read_coco(p)[0]
    >>> r.image, r.label, r.box
    ('a.png', 'dirt', (1.0, 2.0, 30.0, 20.0))
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import fail
from ...io import read_json
from ._anchors import BoxRecord, mask_record, polygon_record
from ._regions import runs_to_mask

__all__ = ["read_coco", "rle_string_counts"]


def rle_string_counts(s: str) -> np.ndarray:
    """Run lengths ``(n,)`` int64 of COCO's compressed RLE string (pycocotools' ``rleFrString``, vectorised).

    Each count is a little-endian run of 5-bit groups (character - 48; bit 0x20: more groups follow; bit 0x10 of
    the last group: negative), and from the third count on each is stored as its difference from the count two
    before. pycocotools decodes such strings without checking them (a string whose runs do not fill the mask
    leaves the rest of it unset memory), so the counts are decoded here and checked by the caller.

    Examples:
        >>> rle_string_counts("42101O").tolist()  # pycocotools.mask.encode of a 3 x 4 mask
        [4, 2, 1, 2, 2, 1]
    """
    c = np.frombuffer(s.encode("ascii"), np.uint8).astype(np.int64) - 48
    if not len(c) or (c < 0).any() or (c > 63).any() or c[-1] & 0x20:
        raise ValueError("not a COCO RLE string")
    last = (c & 0x20) == 0                        # the last 5-bit group of each count
    group = np.concatenate([[0], np.cumsum(last)[:-1]])
    first = np.flatnonzero(np.r_[True, last[:-1]])
    k = np.arange(len(c)) - first[group]          # position of the group within its count
    x = np.bincount(group, weights=((c & 0x1F) << (5 * k)).astype(np.float64)).astype(np.int64)
    neg = (c[last] & 0x10) != 0
    x[neg] -= np.left_shift(1, 5 * (k[last][neg] + 1))
    out = x.copy()
    out[2::2] = np.cumsum(x[2::2])                 # counts m > 2 are differences from count m - 2
    out[3::2] = x[1] + np.cumsum(x[3::2]) if len(x) > 3 else x[3::2]
    return out


def _rle(seg: dict, size, path: Path, rec: str) -> np.ndarray:
    """A run-length ``segmentation`` ``{"size": [h, w], "counts": list or string}`` -> ``(h, w)`` bool
    (column-major runs, unset first)."""
    try:
        h, w = (int(v) for v in seg["size"])
        counts = seg["counts"]
        if isinstance(counts, str):
            c = rle_string_counts(counts)
        elif isinstance(counts, list) and counts:
            c = np.asarray(counts, np.int64)
        else:
            raise ValueError
        if c.ndim != 1 or (c < 0).any() or c.sum() != h * w:
            raise ValueError
    except (KeyError, TypeError, ValueError, UnicodeEncodeError):
        raise fail("a run-length segmentation needs 'size' [h, w] and 'counts' (run lengths summing to h x w, or "
                   "COCO's compressed string of them)", path, rec, "segmentation") from None
    if size is not None and (w, h) != tuple(size):
        raise fail(f"the mask is {w}x{h}, its image {size[0]}x{size[1]}", path, rec, "segmentation.size")
    return runs_to_mask(c, h, w, column_major=True)


def _list(d: dict, key: str, path: Path) -> list:
    v = d.get(key)
    if not isinstance(v, list):
        raise fail(f"'{key}' must be a list", path, None, key)
    return v


def read_coco(path: str | Path) -> list[BoxRecord]:
    """Box records of a COCO detection file.

    Raises:
        OffroadError: malformed JSON, missing lists, duplicate ids, an annotation naming an unknown
            image or category, a bbox that is not 4 numbers; each naming file, record and field.
    """
    path = Path(path)
    d = read_json(path)
    if not isinstance(d, dict):
        raise fail("a COCO file is a JSON object", path)
    images: dict = {}
    for i, im in enumerate(_list(d, "images", path)):
        rec = f"images[{i}]"
        if not isinstance(im, dict) or "id" not in im or not isinstance(im.get("file_name"), str):
            raise fail("an image needs 'id' and 'file_name'", path, rec, "file_name")
        if im["id"] in images:
            raise fail(f"duplicate image id {im['id']!r}", path, rec, "id")
        size = None
        if "width" in im and "height" in im:
            try:
                size = (int(im["width"]), int(im["height"]))
            except (TypeError, ValueError):
                raise fail("'width'/'height' must be integers", path, rec, "width") from None
        images[im["id"]] = (im["file_name"], size)
    cats: dict = {}
    for i, c in enumerate(_list(d, "categories", path)):
        if not isinstance(c, dict) or "id" not in c or not isinstance(c.get("name"), str) or not c["name"].strip():
            raise fail("a category needs 'id' and a non-empty 'name'", path, f"categories[{i}]", "name")
        cats[c["id"]] = c["name"].strip()
    out: list[BoxRecord] = []
    for i, a in enumerate(_list(d, "annotations", path)):
        rec = f"annotations[{i}]" + (f" (id {a.get('id')})" if isinstance(a, dict) and "id" in a else "")
        if not isinstance(a, dict):
            raise fail("an annotation must be an object", path, rec)
        if a.get("image_id") not in images:
            raise fail(f"image_id {a.get('image_id')!r} is not in 'images'", path, rec, "image_id")
        if a.get("category_id") not in cats:
            raise fail(f"category_id {a.get('category_id')!r} is not in 'categories'", path, rec, "category_id")
        name, size = images[a["image_id"]]
        seg = a.get("segmentation")
        if isinstance(seg, list) and seg:
            for k, ring in enumerate(seg):
                try:
                    v = np.asarray(ring, np.float64).reshape(-1, 2)
                    if len(ring) % 2 or len(v) < 3:
                        raise ValueError
                except (TypeError, ValueError):
                    raise fail(f"segmentation[{k}] must be [x0, y0, x1, y1, ...] with >= 3 points, got {str(ring)[:80]}",
                               path, rec, f"segmentation[{k}]") from None
                out.append(polygon_record(name, cats[a["category_id"]], v, path, f"{rec}, image '{name}'",
                                          f"segmentation[{k}]", size, "file_name"))
            continue
        if isinstance(seg, dict):
            out.append(mask_record(name, cats[a["category_id"]], 0, 0, _rle(seg, size, path, f"{rec}, image '{name}'"),
                                   path, f"{rec}, image '{name}'", "segmentation", size, "file_name"))
            continue
        bb = a.get("bbox")
        try:
            if not isinstance(bb, (list, tuple)) or len(bb) != 4:
                raise ValueError
            box = tuple(float(v) for v in bb)
        except (TypeError, ValueError):
            raise fail(f"'bbox' must be 4 numbers [x, y, w, h], got {bb!r}", path, rec, "bbox") from None
        out.append(BoxRecord(name, cats[a["category_id"]], box, path, f"{rec}, image '{name}'", "bbox", size, "file_name"))
    return out
