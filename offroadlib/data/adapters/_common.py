"""Shared plumbing for dataset adapters: output layout, file placement, splits by sequence.

Output layout. ``--out`` names either the manifest file (``/tmp/r.yaml``) or a folder
(``/tmp/r/``, manifest ``/tmp/r/manifest.yaml``). Manifest paths may not leave the manifest's
folder (:mod:`offroadlib.data.manifest`), so an adapter never points at the dataset root: it places
(hard-links when the file system allows, else copies) images and writes converted files into a
data folder beside the manifest, ``<out_dir>/<stem>/`` (``/tmp/r/`` for ``/tmp/r.yaml``; for a
folder output the folder itself). Files are first written to a hidden staging folder that is
renamed into place once complete, and the manifest is written last, atomically: a failed import
leaves no manifest and no half-filled data folder.
"""
from __future__ import annotations

import contextlib
import csv
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Iterator, Optional

import numpy as np

from ...errors import fail
from ..manifest import Manifest, load_manifest, save_manifest
from ..records import Frame

__all__ = ["OutputLayout", "output_layout", "place_file", "staged_output", "read_split_file",
           "apply_split", "write_manifest", "check_one_size", "image_size", "rigid", "quat_to_matrix", "MARKER"]

MARKER = ".offroadlib-import"
SPLIT_VALUES = {"train": "train", "dev": "train", "test": "test", "val": "test", "holdout": "test",
                "": None, "none": None, "-": None}


class OutputLayout:
    """Where an import writes: ``manifest`` (the YAML path) and ``data`` (folder for files).

    ``rel(p)`` gives the manifest-relative path of a file placed under ``data``.
    """

    def __init__(self, manifest: Path, data: Path):
        self.manifest = manifest
        self.data = data

    @property
    def root(self) -> Path:
        return self.manifest.parent

    def rel(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.root)).as_posix()


def output_layout(out: str | Path) -> OutputLayout:
    """Interpret ``--out``: a ``.yaml``/``.yml`` file, else a folder holding ``manifest.yaml``.

    Examples:
        >>> lay = output_layout("/tmp/x/r.yaml")
        >>> str(lay.manifest), str(lay.data), lay.rel(lay.data / "images" / "a.png")
        ('/tmp/x/r.yaml', '/tmp/x/r', 'r/images/a.png')
        >>> lay = output_layout("/tmp/x/out")
        >>> str(lay.manifest), lay.rel(lay.data / "images" / "a.png")
        ('/tmp/x/out/manifest.yaml', 'images/a.png')
    """
    out = Path(out).absolute()
    if out.suffix.lower() in (".yaml", ".yml"):
        return OutputLayout(out, out.parent / out.stem)
    return OutputLayout(out / "manifest.yaml", out)


def place_file(src: Path, dest: Path, link: bool = True) -> Path:
    """Hard-link ``src`` to ``dest`` when ``link`` and possible (same file system), else copy it.

    A hard link shares the bytes with the dataset: offroadlib only ever replaces files (atomic
    writes), which breaks the link, but a tool writing into the file in place would change the
    dataset too; pass ``link=False`` (CLI ``--copy``) to copy.
    """
    dest.parent.mkdir(parents=True, exist_ok=True)
    if not src.is_file():
        raise fail("file not found", src)
    if link:
        try:
            os.link(src, dest)
            return dest
        except OSError:
            pass
    shutil.copyfile(src, dest)
    return dest


@contextlib.contextmanager
def staged_output(layout: OutputLayout) -> Iterator[Path]:
    """Yield a hidden staging folder; on success it replaces ``layout.data``, on error it vanishes.

    For a folder output (``layout.data == layout.root``) the staging folder's content is moved in
    file by file instead (the folder may hold other things). An existing data folder is replaced
    (or, for a folder output, filled) only when it is empty or was written by an earlier import
    (it carries the marker file ``MARKER``): ``--out`` naming a dataset folder never deletes it.
    """
    if layout.data.exists() and not (layout.data / MARKER).is_file() and (
            not layout.data.is_dir() or any(p.name != layout.manifest.name for p in layout.data.iterdir())):
        raise fail(f"exists and was not written by an offroadlib import (no {MARKER}); choose another --out",
                   layout.data, None, "--out")
    layout.root.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{layout.data.name}.staging.", dir=layout.root))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)
    try:
        (stage / MARKER).write_text("written by offroadlib import; replaced by the next import to this path\n")
        yield stage
        if layout.data == layout.root:
            for p in sorted(stage.rglob("*")):
                if p.is_file():
                    d = layout.root / p.relative_to(stage)
                    d.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(p, d)
            shutil.rmtree(stage)
        else:
            old = None
            if layout.data.exists():
                old = layout.data.with_name(f".{layout.data.name}.old.{os.getpid()}")
                os.replace(layout.data, old)
            os.replace(stage, layout.data)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def write_manifest(m: Manifest, layout: OutputLayout) -> Manifest:
    """Save ``m`` atomically at ``layout.manifest`` and reload it (full validation)."""
    save_manifest(m, layout.manifest)
    return load_manifest(layout.manifest)


def read_split_file(path: str | Path, column: Optional[str] = None) -> dict[str, Optional[str]]:
    """Read a split CSV into ``{key: 'train' | 'test' | None}``.

    The CSV has a header. The key column is ``file`` (a file name; its stem also matches) or
    ``sequence``; the split column is ``column`` or the first of ``split``,
    ``rugd_conventional_split``, ``recommended_use``. Values: train/dev -> train, test/val/holdout
    -> test, empty -> None. Anything else raises.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise fail("split file not found", path) from None
    if not rows:
        raise fail("split file has no rows", path)
    cols = list(rows[0].keys())
    key = "file" if "file" in cols else "sequence" if "sequence" in cols else None
    if key is None:
        raise fail(f"split file needs a 'file' or 'sequence' column, has {cols}", path, None, "header")
    if column is None:
        column = next((c for c in ("split", "rugd_conventional_split", "recommended_use") if c in cols), None)
    if column is None or column not in cols:
        raise fail(f"split column {column!r} not in {cols}", path, None, "header")
    out: dict[str, Optional[str]] = {}
    for i, r in enumerate(rows, start=2):
        v = (r.get(column) or "").strip().lower()
        if v not in SPLIT_VALUES:
            raise fail(f"unknown split value {v!r} (known: {sorted(k for k in SPLIT_VALUES if k)})",
                       path, f"line {i}", column)
        k = (r.get(key) or "").strip()
        out[k] = SPLIT_VALUES[v]
        if key == "file":
            out.setdefault(Path(k).stem, SPLIT_VALUES[v])
    return out


def apply_split(frames: list[Frame], split: Optional[dict[str, Optional[str]]] = None,
                test_sequences: Iterable[str] = (), source: str = "split") -> None:
    """Set ``frame.split`` from a split table (keyed by frame id, file stem or sequence) and/or a
    list of test sequences (every other frame becomes train). Raises if one sequence ends up in
    both train and test (a split by frame leaks scenes between training and testing)."""
    test_sequences = set(test_sequences)
    for f in frames:
        if split is not None:
            for k in (f.id, Path(f.image).stem, f.sequence):
                if k is not None and k in split:
                    f.split = split[k]
                    break
        if test_sequences:
            f.split = "test" if f.sequence in test_sequences else "train"
    if test_sequences:
        missing = test_sequences - {f.sequence for f in frames}
        if missing:
            raise fail(f"test sequences not in the data: {sorted(missing)}", None, None, "--test-sequences")
    seqs: dict[str, set] = {}
    for f in frames:
        if f.sequence is not None and f.split is not None:
            seqs.setdefault(f.sequence, set()).add(f.split)
    mixed = sorted(s for s, v in seqs.items() if len(v) > 1)
    if mixed:
        raise fail(f"sequences {mixed} have frames in both train and test (split by sequence, never by frame)",
                   source)


def check_one_size(sizes: dict[str, tuple[int, int]], what: str = "image") -> tuple[int, int]:
    """All ``{name: (W, H)}`` equal, else an error naming the odd files; returns ``(W, H)``."""
    vals = list(sizes.values())
    if not vals:
        raise fail(f"no {what}s found")
    ref = max(set(vals), key=vals.count)
    odd = [f"{k} ({w}x{h})" for k, (w, h) in sizes.items() if (w, h) != ref]
    if odd:
        raise fail(f"all {what}s must have one size; most are {ref[0]}x{ref[1]}, these differ: "
                   + ", ".join(odd[:10]) + (" ..." if len(odd) > 10 else ""))
    return ref


def image_size(path: Path) -> tuple[int, int]:
    """``(W, H)`` of an image file, turned upright by its EXIF orientation as :func:`offroadlib.io.read_image`
    reads it, without decoding its pixels where possible."""
    from PIL import Image

    from ...orientation import upright_size

    try:
        with Image.open(path) as im:
            size = upright_size(im)
            im.verify()  # walks the chunks / markers and their checksums without decoding: catches truncation
        return size
    except Exception as exc:
        raise fail(f"cannot read image ({_first_line(exc)})", path) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def read_pixels(path: Path, what: str = "mask") -> np.ndarray:
    """Decode an image file's pixels (a mask, a depth map); a truncated or foreign file is an OffroadError."""
    from skimage import io as skio

    try:
        return np.asarray(skio.imread(path))
    except Exception as exc:  # imageio / PIL raise many types
        raise fail(f"cannot decode {what} ({_first_line(exc)})", path) from None


@contextlib.contextmanager
def from_source(path: Path | str, fields: Optional[dict[str, str]] = None) -> Iterator[None]:
    """Turn a pydantic ValidationError raised while building manifest models from ``path``'s values
    into one OffroadError naming ``path`` and the field (``fields`` maps model names to the file's names)."""
    from pydantic import ValidationError

    try:
        yield
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err["loc"]) or None
        if fields and loc:
            loc = fields.get(loc.split(".")[0], loc)
        raise fail(err["msg"].removeprefix("Value error, "), path, None, loc) from None


def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(4, 4)`` from a ``(3, 3)`` rotation and ``(3,)`` translation."""
    m = np.eye(4)
    m[:3, :3] = R
    m[:3, 3] = t
    return m


def quat_to_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """Rotation ``(3, 3)`` of a (normalised) quaternion ``[w, x, y, z]``."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([x, y, z, w]).as_matrix()
