"""Folder adapter: any folder of images (optionally masks matched by file stem), no calibration.

Every image (``.png``, ``.jpg``, ``.jpeg``, ``.bmp``, ``.tif``; searched recursively) becomes a
frame whose id is its path below ``root`` without suffix (``/`` -> ``__``) and whose ``sequence``
is its sub-folder (none at the top level); ``source`` records that path (``images/a.png``), so an
annotation file drawn on the original folder still finds its frame (:mod:`offroadlib.data.adapters._anchors`
matches on it). All images must have one size (``calibration.image_size`` only: no projection, no
mapping). Masks are matched by file stem; a mask whose stem matches no image is an error, so is one
of another size. Masks are id PNGs, or colour PNGs with ``colors=TABLE``: a class table
(``id name R G B`` per line, as RUGD's colormap, or a CSV with columns ``id,name,r,g,b``) that
becomes the manifest's ``classes``; a colour not in the table is an error naming the mask, the
colour and its pixel count.

Examples:
    >>> import tempfile, pathlib, numpy as np
    >>> from offroadlib.io import write_png
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for n in ("a", "b"):
    ...     _ = write_png(d / "in" / f"{n}.png", np.zeros((4, 6, 3), np.uint8))
    >>> m = import_folder(d / "in", d / "out.yaml")
    >>> [f.id for f in m.frames], [f.source for f in m.frames], m.calibration.image_size
    (['a', 'b'], ['a.png', 'b.png'], (6, 4))
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ...errors import fail
from ...io import write_png
from ..manifest import Manifest
from ..records import Calibration, ClassInfo, Frame
from .raw_images import check_bit_depth, low_bits_note, scale16
from ._common import (apply_split, check_one_size, image_size, output_layout, place_file, read_split_file,
                      read_pixels, staged_output, write_manifest)

__all__ = ["import_folder", "read_color_table", "IMAGE_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def import_folder(root: str | Path, out: str | Path, masks: Optional[str | Path] = None,
                  split: Optional[str | Path] = None, split_column: Optional[str] = None,
                  test_sequences: tuple[str, ...] = (), dataset: str = "folder", pattern: str = "**/*",
                  link: bool = True, colors: Optional[str | Path] = None, bit_depth: Optional[int] = None,
                  notes: Optional[list] = None) -> Manifest:
    """Turn a folder of images into a manifest.

    Args:
        root: image folder (searched recursively; hidden files and ``masks`` skipped).
        out: manifest path (``.yaml``) or output folder.
        masks: optional folder of masks, matched to images by file stem (id PNGs, or colour PNGs with ``colors``).
        colors: class colour table for colour masks (see the module docstring).
        pattern: glob below ``root`` selecting the images (e.g. ``"*/image_left_color/*.png"``).
        link: hard-link images into the output when possible (False: copy).
        bit_depth: the images are 16-bit with data of this many bits (9-16, e.g. 12 for a 12-bit sensor): each is
            written as an 8-bit PNG of its top 8 bits instead of linked (16-bit files are otherwise read by their
            top byte). Without it, 16-bit images whose top two bits stay unused get a line in ``notes``.
        notes: a list the import appends its remarks to.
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
    if colors and mroot is None:
        raise fail("--colors needs --masks (the colour masks to convert)", colors, None, "--colors")
    classes = read_color_table(colors) if colors else None
    if bit_depth is not None:
        bit_depth = check_bit_depth(bit_depth)
    elif notes is not None:
        notes.extend(_low_bits_note(imgs[:10]))
    lay = output_layout(out)
    frames = []
    from skimage import io as skio

    with staged_output(lay) as stage:
        for p in imgs:
            rel = p.relative_to(root)
            fid = "__".join(rel.with_suffix("").parts)
            seq = "/".join(rel.parts[:-1]) or None
            suf = ".png" if bit_depth is not None else p.suffix.lower()
            if bit_depth is not None:
                write_png(stage / "images" / f"{fid}.png", _scaled(p, bit_depth))
            else:
                place_file(p, stage / "images" / f"{fid}{suf}", link=link)
            f = Frame(id=fid, image=lay.rel(lay.data / "images" / f"{fid}{suf}"), sequence=seq, source=rel.as_posix())
            if p.stem in mask_of:
                mp = mask_of[p.stem]
                m = read_pixels(mp, "mask")
                if classes is not None:
                    write_png(stage / "masks" / f"{fid}.png", _color_mask(m, classes, mp, (h, w)))
                else:
                    if m.ndim != 2 or m.shape != (h, w):
                        raise fail(f"mask has shape {m.shape}, expected ({h}, {w}) class ids "
                                   "(colour masks need --colors TABLE)", mp)
                    place_file(mp, stage / "masks" / f"{fid}.png", link=link)
                f.mask = lay.rel(lay.data / "masks" / f"{fid}.png")
            frames.append(f)
        apply_split(frames, read_split_file(split, split_column) if split else None, test_sequences,
                    str(split) if split else "--test-sequences")
        m = Manifest(dataset=dataset, calibration=Calibration(image_size=(w, h)), frames=frames, classes=classes)
    return write_manifest(m, lay)


def _read16(p: Path) -> np.ndarray:
    """An image's samples at their stored depth: PNGs through kornia-rs (Pillow reads 16-bit RGB PNGs as 8 bits),
    grey ``(H, W)`` or colour ``(H, W, C)``; other files through scikit-image."""
    if p.suffix.lower() == ".png":
        try:
            from kornia_rs import io as kio

            px = np.asarray(kio.read_image(str(p)))
            return px[..., 0] if px.ndim == 3 and px.shape[2] == 1 else px
        except Exception:  # noqa: BLE001  (kornia-rs refuses some PNGs: scikit-image reads them or says why)
            pass
    return read_pixels(p, "image")


def _scaled(p: Path, bits: int) -> np.ndarray:
    """A 16-bit image of ``bits``-bit data as uint8 (its top 8 bits); anything else is one error naming the file."""
    px = _read16(p)
    if px.dtype != np.uint16:
        raise fail(f"--bit-depth {bits} is for 16-bit images; this one holds {px.dtype} samples", p, None, "--bit-depth")
    try:
        return scale16(px, bits)
    except ValueError as exc:
        raise fail(str(exc), p, None, "--bit-depth") from None


def _low_bits_note(paths: list[Path]) -> list[str]:
    """A note when the first images are 16-bit and their samples leave the top two bits unused (12-bit data)."""
    tops = [int(px.max()) for px in (_read16(p) for p in paths) if px.dtype == np.uint16 and px.size]
    return low_bits_note(max(tops), read=f"; the first {len(tops)} read") if tops else []


def read_color_table(path: str | Path) -> list[ClassInfo]:
    """A class colour table: ``id name R G B`` lines (RUGD's colormap format) or a CSV with a header
    ``id,name,r,g,b``. Ids and colours must be unique.

    Examples:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
        >>> _ = p.write_text("id,name,r,g,b\\n0,road,128,128,128\\n1,grass,0,200,0\\n")
        >>> [(c.id, c.name, c.color) for c in read_color_table(p)]
        [(0, 'road', (128, 128, 128)), (1, 'grass', (0, 200, 0))]
    """
    import csv

    from .rugd import read_colormap

    path = Path(path)
    if not path.is_file():
        raise fail("colour table not found", path, None, "--colors")
    if path.suffix.lower() != ".csv":
        return read_colormap(path)
    rows = list(csv.DictReader(path.read_text(encoding="utf-8").splitlines()))
    need = {"id", "name", "r", "g", "b"}
    if not rows or not need <= set(rows[0]):
        raise fail(f"a colour table CSV needs the columns {sorted(need)}", path, None, "header")
    out = []
    for i, r in enumerate(rows, start=2):
        try:
            out.append(ClassInfo(id=int(r["id"]), name=r["name"].strip(), color=(int(r["r"]), int(r["g"]), int(r["b"]))))
        except (TypeError, ValueError) as exc:
            raise fail(f"bad entry {dict(r)} ({str(exc).splitlines()[0]})", path, f"line {i}") from None
    for what, vals in (("id", [c.id for c in out]), ("colour", [c.color for c in out])):
        if len(set(vals)) != len(vals):
            raise fail(f"duplicate {what} in the colour table", path, None, what)
    return out


def _color_mask(rgb: np.ndarray, classes: list[ClassInfo], path: Path, hw: tuple[int, int]) -> np.ndarray:
    """Colour mask ``(H, W, 3|4)`` -> ids ``(H, W)`` uint8/uint16 through the table (unknown colours: error)."""
    from .rugd import colors_to_ids

    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.shape[:2] != hw:
        raise fail(f"colour mask has shape {rgb.shape}, expected ({hw[0]}, {hw[1]}, 3)", path)
    ids, unknown = colors_to_ids(np.ascontiguousarray(rgb[..., :3]).astype(np.uint8), classes)
    if unknown:
        top = sorted(unknown.items(), key=lambda kv: -kv[1])[:5]
        raise fail(f"{len(unknown)} colour(s) not in the table, e.g. " + ", ".join(f"{list(c)} ({n} px)" for c, n in top),
                   path, None, "--colors")
    return ids.astype(np.uint8 if ids.max() < 256 else np.uint16)
