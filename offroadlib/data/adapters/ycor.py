"""YCOR adapter (Yamaha-CMU Off-Road, Maturana et al. FSR 2017): images + palette masks -> manifest.

A YCOR folder holds ``images/NNNN.jpg``, palette-PNG ``masks/NNNN.png`` (the palette INDEX is the
class id, read by :func:`offroadlib.io.read_mask`), ``classes.csv`` (``id,name,r,g,b``) and
optionally ``split.csv`` (``file,image,mask,group,...``: near-duplicate groups). Each group becomes
a manifest ``sequence``, and the split is drawn by group (never by frame): a seeded permutation of
the groups gives ``test_fraction`` of them to ``test``, ``val_fraction`` to ``val``, the rest to
``train``. Without ``split.csv`` every frame is its own group. No calibration, LiDAR or poses:
``calibration.image_size`` only. Masks are placed byte for byte (no re-encoding).

Examples:
    >>> import numpy as np
    >>> s = split_groups(["a", "b", "c", "d", "e"], val_fraction=0.2, test_fraction=0.2, seed=0)
    >>> sorted(s.values()).count("train"), sorted(s.values()).count("val"), sorted(s.values()).count("test")
    (3, 1, 1)
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ...errors import fail
from ..manifest import Manifest
from ..records import Calibration, ClassInfo, Frame
from ._common import check_one_size, image_size, output_layout, place_file, staged_output, write_manifest

__all__ = ["read_classes_csv", "split_groups", "import_ycor"]


def read_classes_csv(path: str | Path) -> list[ClassInfo]:
    """``id,name,r,g,b`` rows -> class table (ids unique)."""
    path = Path(path)
    if not path.is_file():
        raise fail("class table not found (expected classes.csv: id,name,r,g,b)", path)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    need = {"id", "name", "r", "g", "b"}
    if not rows or not need <= set(rows[0]):
        raise fail(f"classes.csv needs columns {sorted(need)}", path, None, "header")
    out = []
    for i, r in enumerate(rows, start=2):
        try:
            out.append(ClassInfo(id=int(r["id"]), name=r["name"].strip(),
                                 color=(int(r["r"]), int(r["g"]), int(r["b"]))))
        except (TypeError, ValueError) as exc:
            raise fail(f"bad class row ({str(exc).splitlines()[0]})", path, f"line {i}") from None
    if len({c.id for c in out}) != len(out):
        raise fail("duplicate class id", path)
    return out


def split_groups(groups: Sequence[str], val_fraction: float = 0.2, test_fraction: float = 0.2,
                 seed: int = 0) -> dict[str, str]:
    """``{group: 'train' | 'val' | 'test'}`` from a seeded permutation of the distinct groups.

    At least one group goes to each of val / test when its fraction is > 0 and there are >= 3 groups.
    """
    if not (0 <= val_fraction < 1 and 0 <= test_fraction < 1 and val_fraction + test_fraction < 1):
        raise fail(f"need 0 <= val, test fractions and val + test < 1, got {val_fraction}, {test_fraction}",
                   None, None, "--val-fraction")
    uniq = sorted(set(groups))
    perm = np.random.default_rng(seed).permutation(len(uniq))
    n = len(uniq)
    n_test = max(int(test_fraction > 0 and n >= 3), int(round(test_fraction * n)))
    n_val = max(int(val_fraction > 0 and n >= 3), int(round(val_fraction * n)))
    out = {}
    for rank, i in enumerate(perm):
        out[uniq[i]] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    return out


def _read_groups(path: Path) -> dict[str, str]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "file" not in rows[0] or "group" not in rows[0]:
        raise fail("split.csv needs 'file' and 'group' columns", path, None, "header")
    return {r["file"].strip(): str(r["group"]).strip() for r in rows}


def import_ycor(root: str | Path, out: str | Path, val_fraction: float = 0.2, test_fraction: float = 0.2,
                seed: int = 0, link: bool = True, classes: Optional[str | Path] = None) -> Manifest:
    """Convert a YCOR folder into a manifest with splits by near-duplicate group.

    Args:
        root: folder with ``images/``, ``masks/``, ``classes.csv`` and optionally ``split.csv``.
        out: manifest path (``.yaml``) or output folder.
        val_fraction, test_fraction: shares of the GROUPS held out for validation and test.
        seed: seed of the group permutation.
        classes: class table (default ``root/classes.csv``).
    Returns:
        The written manifest (reloaded and validated); frames carry ``sequence`` = ``group-<id>``.
    Raises:
        OffroadError: no images, a mask without an image, images of several sizes, bad tables.
    """
    root = Path(root)
    img_dir, mask_dir = root / "images", root / "masks"
    images = {p.stem: p for p in sorted(img_dir.glob("*")) if p.suffix.lower() in (".jpg", ".jpeg", ".png")} \
        if img_dir.is_dir() else {}
    if not images:
        raise fail("no images found (expected images/*.jpg)", img_dir)
    masks = {p.stem: p for p in sorted(mask_dir.glob("*.png"))} if mask_dir.is_dir() else {}
    orphans = sorted(set(masks) - set(images))
    if orphans:
        raise fail(f"masks without an image: {orphans[:10]}", mask_dir)
    table = read_classes_csv(Path(classes) if classes else root / "classes.csv")
    groups = _read_groups(root / "split.csv") if (root / "split.csv").is_file() else {}
    group_of = {stem: groups.get(stem, f"frame-{stem}") for stem in images}
    splits = split_groups(list(group_of.values()), val_fraction, test_fraction, seed)
    w, h = check_one_size({str(p): image_size(p) for p in images.values()})
    for stem, p in masks.items():
        if image_size(p) != (w, h):
            raise fail(f"mask is {image_size(p)[0]}x{image_size(p)[1]}, images are {w}x{h}", p)
    lay = output_layout(out)
    frames = []
    with staged_output(lay) as stage:
        for stem, img in images.items():
            g = group_of[stem]
            f = Frame(id=stem, image=lay.rel(lay.data / "images" / img.name), sequence=f"group-{g}", split=splits[g])
            place_file(img, stage / "images" / img.name, link=link)
            if stem in masks:
                place_file(masks[stem], stage / "masks" / masks[stem].name, link=link)
                f.mask = lay.rel(lay.data / "masks" / masks[stem].name)
            frames.append(f)
        m = Manifest(dataset="ycor", calibration=Calibration(image_size=(w, h)), classes=table,
                     ignore_ids=[c.id for c in table if c.name.strip().lower() == "void"], frames=frames)
    return write_manifest(m, lay)
