"""Folder adapter: any folder of images (optionally id masks matched by file stem), no calibration.

Every image (``.png``, ``.jpg``, ``.jpeg``, ``.bmp``, ``.tif``; searched recursively) becomes a
frame whose id is its path below ``root`` without suffix (``/`` -> ``__``) and whose ``sequence``
is its sub-folder (none at the top level). All images must have one size (``calibration.image_size``
only: no projection, no mapping). Masks (single-channel id PNGs) are matched by file stem;
a mask whose stem matches no image is an error, so is one of another size.

Examples:
    >>> import tempfile, pathlib, numpy as np
    >>> from offroadlib.io import write_png
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for n in ("a", "b"):
    ...     _ = write_png(d / "in" / f"{n}.png", np.zeros((4, 6, 3), np.uint8))
    >>> m = import_folder(d / "in", d / "out.yaml")
    >>> [f.id for f in m.frames], m.calibration.image_size
    (['a', 'b'], (6, 4))
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import fail
from ..manifest import Calibration, Frame, Manifest
from ._common import (apply_split, check_one_size, image_size, output_layout, place_file, read_split_file,
                      read_pixels, staged_output, write_manifest)

__all__ = ["import_folder", "IMAGE_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def import_folder(root: str | Path, out: str | Path, masks: Optional[str | Path] = None,
                  split: Optional[str | Path] = None, split_column: Optional[str] = None,
                  test_sequences: tuple[str, ...] = (), dataset: str = "folder", pattern: str = "**/*",
                  link: bool = True) -> Manifest:
    """Turn a folder of images into a manifest.

    Args:
        root: image folder (searched recursively; hidden files and ``masks`` skipped).
        out: manifest path (``.yaml``) or output folder.
        masks: optional folder of id masks, matched to images by file stem.
        pattern: glob below ``root`` selecting the images (e.g. ``"*/image_left_color/*.png"``).
        link: hard-link images into the output when possible (False: copy).
    Returns:
        The written manifest (validated).
    Raises:
        OffroadError: no images, images of several sizes, duplicate stems with masks, a mask
            without an image or of another size.
    """
    root = Path(root)
    if not root.is_dir():
        raise fail("image folder not found", root)
    mroot = Path(masks).resolve() if masks else None
    imgs = sorted(p for p in root.glob(pattern) if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                  and not any(s.startswith(".") for s in p.relative_to(root).parts)
                  and not (mroot and p.resolve().is_relative_to(mroot)))
    if not imgs:
        raise fail(f"no images ({', '.join(IMAGE_SUFFIXES)}) found", root)
    w, h = check_one_size({str(p.relative_to(root)): image_size(p) for p in imgs})
    mask_of: dict[str, Path] = {}
    if mroot is not None:
        if not mroot.is_dir():
            raise fail("mask folder not found", masks)
        mask_of = {p.stem: p for p in sorted(mroot.rglob("*.png"))}
        stems = [p.stem for p in imgs]
        dup = sorted({s for s in stems if stems.count(s) > 1} & set(mask_of))
        if dup:
            raise fail(f"several images share the stems {dup[:10]}: masks cannot be matched by name", root)
        orphans = sorted(set(mask_of) - set(stems))
        if orphans:
            raise fail(f"masks without an image: {orphans[:10]}", masks)
    lay = output_layout(out)
    frames = []
    from skimage import io as skio

    with staged_output(lay) as stage:
        for p in imgs:
            rel = p.relative_to(root)
            fid = "__".join(rel.with_suffix("").parts)
            seq = "/".join(rel.parts[:-1]) or None
            place_file(p, stage / "images" / f"{fid}{p.suffix.lower()}", link=link)
            f = Frame(id=fid, image=lay.rel(lay.data / "images" / f"{fid}{p.suffix.lower()}"), sequence=seq)
            if p.stem in mask_of:
                mp = mask_of[p.stem]
                m = read_pixels(mp, "mask")
                if m.ndim != 2 or m.shape != (h, w):
                    raise fail(f"mask has shape {m.shape}, expected ({h}, {w}) class ids", mp)
                place_file(mp, stage / "masks" / f"{fid}.png", link=link)
                f.mask = lay.rel(lay.data / "masks" / f"{fid}.png")
            frames.append(f)
        apply_split(frames, read_split_file(split, split_column) if split else None, test_sequences,
                    str(split) if split else "--test-sequences")
        m = Manifest(dataset=dataset, calibration=Calibration(image_size=(w, h)), frames=frames)
    return write_manifest(m, lay)
