"""RUGD adapter: images + colour masks -> manifest with class-id masks.

RUGD (Wigness et al., IROS 2019) ships ``images/<seq>_<frame>.png``, colour-coded
``annotations/<seq>_<frame>.png`` and ``RUGD_annotation-colormap.txt`` (``id name R G B`` per
line). Colours are converted to ids by exact match (RGB packed into one int, ``np.searchsorted``
against the sorted palette); colours not in the colormap are reported as an error, never mapped to
a neighbour. No calibration, LiDAR or poses exist: ``calibration.image_size`` only.

Examples:
    >>> import numpy as np
    >>> from offroadlib.data.records import ClassInfo
    >>> cls = [ClassInfo(id=0, name="void", color=(0, 0, 0)), ClassInfo(id=3, name="grass", color=(0, 102, 0))]
    >>> rgb = np.array([[[0, 102, 0], [0, 0, 0]], [[9, 9, 9], [0, 102, 0]]], np.uint8)
    >>> ids, unknown = colors_to_ids(rgb, cls)
    >>> ids.tolist(), unknown
    ([[3, 0], [-1, 3]], {(9, 9, 9): 1})
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

import numpy as np

from ...checks import check_shape
from ...errors import fail
from ...io import lookup_colors, write_png
from ..manifest import Manifest
from ..records import Calibration, ClassInfo, Frame
from ._common import (apply_split, check_one_size, image_size, output_layout, place_file, read_split_file,
                      read_pixels, staged_output, write_manifest)

__all__ = ["read_colormap", "colors_to_ids", "sequence_of", "import_rugd", "COLORMAP_NAME"]

COLORMAP_NAME = "RUGD_annotation-colormap.txt"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def read_colormap(path: str | Path) -> list[ClassInfo]:
    """Read ``id name R G B`` lines into a class table (ids and colours must be unique)."""
    path = Path(path)
    if not path.is_file():
        raise fail("colormap file not found", path)
    out: list[ClassInfo] = []
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) != 5:
            raise fail(f"expected 'id name R G B', got {line!r}", path, f"line {i}")
        try:
            cid, r, g, b = int(parts[0]), int(parts[2]), int(parts[3]), int(parts[4])
            out.append(ClassInfo(id=cid, name=parts[1], color=(r, g, b)))
        except ValueError as exc:
            raise fail(f"bad entry {line!r} ({str(exc).splitlines()[0]})", path, f"line {i}") from None
    if not out:
        raise fail("colormap has no entries", path)
    for what, vals in (("id", [c.id for c in out]), ("colour", [c.color for c in out])):
        if len(set(vals)) != len(vals):
            raise fail(f"duplicate {what} in colormap", path)
    return out


def _pack(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.astype(np.int64)
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]


def colors_to_ids(rgb: np.ndarray, classes: list[ClassInfo]) -> tuple[np.ndarray, dict[tuple[int, int, int], int]]:
    """Exact colour -> class id lookup.

    Args:
        rgb: colour mask ``(H, W, 3)`` uint8.
        classes: the class table (colour per id).
        link: hard-link images into the output when possible (False: copy).
    Returns:
        ``ids`` ``(H, W)`` int32 (``-1`` where the colour is unknown) and ``{(r, g, b): pixel count}``
        of the unknown colours.
    """
    check_shape(rgb, ("H", "W", 3), "colour mask")
    ids, hit = lookup_colors(rgb, np.asarray([c.color for c in classes]), np.asarray([c.id for c in classes]))
    key = _pack(rgb)
    unknown: dict[tuple[int, int, int], int] = {}
    if not hit.all():
        vals, counts = np.unique(key[~hit], return_counts=True)
        unknown = {(int(v >> 16), int((v >> 8) & 255), int(v & 255)): int(n) for v, n in zip(vals, counts)}
    return ids, unknown


def sequence_of(stem: str) -> str:
    """RUGD sequence from a file stem: ``'trail-11_02001'`` -> ``'trail-11'`` (text before the last ``_<digits>``)."""
    m = re.match(r"^(.*)_(\d+)$", stem)
    return m.group(1) if m else stem


def _find(folder: Path) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES}


def import_rugd(root: str | Path, out: str | Path, split: Optional[str | Path] = None,
                split_column: Optional[str] = None, test_sequences: tuple[str, ...] = (),
                colormap: Optional[str | Path] = None, link: bool = True) -> Manifest:
    """Convert a RUGD folder (``images/``, ``annotations/``, colormap) into a manifest.

    Args:
        root: dataset folder.
        out: manifest path (``.yaml``) or output folder (see :func:`~offroadlib.data.adapters._common.output_layout`).
        split: optional split CSV (``file``/``sequence`` column + split column, e.g. RUGD ``split.csv``).
        test_sequences: sequences to hold out as test (every other frame becomes train).
        colormap: colormap file (default ``root/RUGD_annotation-colormap.txt``).
    Returns:
        The written manifest (reloaded and validated). Frames carry ``sequence`` and ``split``.
    Raises:
        OffroadError: missing folders, images of several sizes, a mask without an image, colours
            not in the colormap (listed with their pixel counts and files).
    """
    root = Path(root)
    images = _find(root / "images")
    if not images:
        raise fail("no images found (expected images/*.png)", root / "images")
    masks = _find(root / "annotations")
    orphans = sorted(set(masks) - set(images))
    if orphans:
        raise fail(f"masks without an image: {orphans[:10]}", root / "annotations")
    classes = read_colormap(Path(colormap) if colormap else root / COLORMAP_NAME) if masks else None
    w, h = check_one_size({str(p): image_size(p) for p in images.values()})
    lay = output_layout(out)
    frames: list[Frame] = []
    unknown_all: dict[str, dict] = {}
    from skimage import io as skio

    with staged_output(lay) as stage:
        for stem, img in images.items():
            f = Frame(id=stem, image=lay.rel(lay.data / "images" / img.name), sequence=sequence_of(stem))
            place_file(img, stage / "images" / img.name, link=link)
            if stem in masks:
                rgb = read_pixels(masks[stem], "mask")[..., :3]
                if rgb.shape[:2] != (h, w):
                    raise fail(f"mask is {rgb.shape[1]}x{rgb.shape[0]}, image is {w}x{h}", masks[stem])
                ids, unknown = colors_to_ids(rgb, classes)
                if unknown:
                    unknown_all[masks[stem].name] = unknown
                    continue
                write_png(stage / "masks" / f"{stem}.png", ids.astype(np.uint8))
                f.mask = lay.rel(lay.data / "masks" / f"{stem}.png")
            frames.append(f)
        if unknown_all:
            lines = [f"{k}: " + ", ".join(f"RGB{c} x{n}" for c, n in list(v.items())[:5]) for k, v in unknown_all.items()]
            raise fail(f"colours not in the colormap in {len(unknown_all)} mask(s): " + "; ".join(lines[:10]),
                       root / "annotations")
        apply_split(frames, read_split_file(split, split_column) if split else None, test_sequences,
                    str(split) if split else "--test-sequences")
        m = Manifest(dataset="rugd", calibration=Calibration(image_size=(w, h)), classes=classes,
                     ignore_ids=[c.id for c in classes if c.name == "void"] if classes else [],
                     frames=frames)
    return write_manifest(m, lay)
