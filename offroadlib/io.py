"""File input/output: atomic writes, safe reads, hashes.

Nothing is ever left half-written: every writer goes to a temporary file in the destination folder
and is renamed into place (``os.replace`` is atomic on POSIX), so a killed process leaves either
the old file or the new one, never a torn one. YAML is only read with ``yaml.safe_load``.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator, Optional

import numpy as np
import yaml

from .errors import fail
from .orientation import read_upright


def _first_line(exc: BaseException) -> str:
    """``Type: first line of the message`` (decoders raise long multi-line texts)."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


__all__ = ["atomic_path", "write_bytes", "write_text", "write_json", "write_yaml", "write_npz", "write_png", "read_yaml",
           "read_json", "read_image", "png_rgb8", "read_png_fast", "read_mask", "lookup_colors", "sha256_file"]


@contextlib.contextmanager
def atomic_path(dest: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; on success it is renamed onto ``dest``.

    On any exception the temporary file is removed and ``dest`` is left untouched.

    Examples:
        >>> import tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> with atomic_path(d / "x.txt") as tmp:
        ...     _ = tmp.write_text("hi")
        >>> (d / "x.txt").read_text()
        'hi'
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp" + dest.suffix, dir=dest.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():  # mkstemp makes 0600 files: give the usual umask-respecting mode
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(dest: str | Path, data: bytes) -> Path:
    """Atomically write ``data`` to ``dest``."""
    with atomic_path(dest) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(dest)


def write_text(dest: str | Path, text: str) -> Path:
    """Atomically write UTF-8 ``text`` to ``dest``."""
    return write_bytes(dest, text.encode("utf-8"))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite(obj: Any) -> Any:
    """``obj`` with NaN / inf floats (also inside numpy arrays) replaced by None: strict JSON (RFC 8259)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def write_json(dest: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` as indented, strict JSON (numpy scalars and arrays converted; NaN and
    inf, which JSON cannot hold, written as ``null``)."""
    return write_text(dest, json.dumps(_finite(obj), indent=2, sort_keys=True, default=_json_default,
                                       allow_nan=False) + "\n")


def write_yaml(dest: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` as block-style YAML."""
    return write_text(dest, yaml.safe_dump(obj, sort_keys=False, default_flow_style=None, width=100))


def write_npz(dest: str | Path, **arrays: np.ndarray) -> Path:
    """Atomically write a compressed ``.npz`` (load it with ``np.load(..., allow_pickle=False)``)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return write_bytes(dest, buf.getvalue())


def write_png(dest: str | Path, image: np.ndarray) -> Path:
    """Atomically write an ``(H, W)`` or ``(H, W, 3|4)`` uint8/uint16 array as PNG."""
    import imageio.v3 as iio

    with atomic_path(Path(dest)) as tmp:
        iio.imwrite(tmp, np.ascontiguousarray(image), extension=".png")
    return Path(dest)


def _read_text(path: Path) -> str:
    """A text file's contents as UTF-8; a missing or unreadable file is one error naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise fail("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise fail(f"cannot read ({exc})", path) from None


def read_yaml(path: str | Path) -> Any:
    """Read YAML safely (``yaml.safe_load``); errors name the file and the line."""
    path = Path(path)
    text = _read_text(path)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise fail(f"{line}malformed YAML ({problem})", path) from None


def read_json(path: str | Path) -> Any:
    """Read JSON; errors name the file and the line."""
    path = Path(path)
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise fail(f"line {exc.lineno}: malformed JSON ({exc.msg})", path) from None


def png_rgb8(path: Path) -> bool:
    """True when ``path`` is a PNG of 8-bit RGB pixels (IHDR bit depth 8, colour type 2)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(26)
    except OSError:
        return False
    return len(head) == 26 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and head[24:26] == b"\x08\x02"


def read_png_fast(path: str | Path) -> Optional[np.ndarray]:
    """An 8-bit RGB PNG decoded by kornia-rs (~6x PIL's speed, the same pixels) into a fresh ``(H, W, 3)``
    uint8 array, else None (then :func:`read_image` reads it or names the problem). For ``segment`` only:
    training reads through :func:`read_image` (README, Reproducibility)."""
    path = Path(path)
    if not png_rgb8(path):
        return None
    try:
        from kornia_rs import io as kio

        img = np.asarray(kio.read_image_png_u8(str(path), "rgb"))
    except Exception:  # noqa: BLE001 - truncated or unusual: read_image gives the clean error
        return None
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        return None
    return np.array(img, dtype=np.uint8, order="C", copy=True)  # numpy-owned memory, like PIL's


def read_image(path: str | Path, record: str | None = None, field: str = "image") -> np.ndarray:
    """Read an RGB image as ``(H, W, 3)`` uint8 (greyscale is broadcast, alpha dropped), turned upright by its
    EXIF orientation (every format but PNG: :mod:`offroadlib.orientation`)."""
    from skimage import io as skio

    path = Path(path)
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    try:
        img = read_upright(path)
        img = skio.imread(path) if img is None else img
    except Exception as exc:  # truncated or not an image: imageio/PIL raise many types
        raise fail(f"cannot decode image {path} ({_first_line(exc)})", None, record, field) from None
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise fail(f"image {path} has shape {img.shape}, expected (H, W, 3)", None, record, field)
    img = img[..., :3]
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise fail(f"image {path} has dtype {img.dtype}, expected uint8", None, record, field)
    return np.ascontiguousarray(img)


def lookup_colors(rgb: np.ndarray, colors: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact colour -> id lookup: ``rgb`` ``(H, W, 3)`` uint8, ``colors`` ``(K, 3)``, ``ids`` ``(K,)``.

    Returns:
        ``(ids (H, W) int32 with -1 where the colour is not in the table, hit (H, W) bool)``.

    Examples:
        >>> ids, hit = lookup_colors(np.array([[[0, 9, 0], [1, 1, 1]]], np.uint8), np.array([[0, 9, 0]]), np.array([4]))
        >>> ids.tolist(), hit.tolist()
        ([[4, -1]], [[True, False]])
    """
    def pack(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a).astype(np.int64)
        return (a[..., 0] << 16) | (a[..., 1] << 8) | a[..., 2]

    pal = pack(np.asarray(colors).reshape(-1, 3))
    order = np.argsort(pal)
    pal_sorted, id_sorted = pal[order], np.asarray(ids, np.int32).reshape(-1)[order]
    key = pack(rgb[..., :3])
    pos = np.clip(np.searchsorted(pal_sorted, key), 0, len(pal_sorted) - 1)
    hit = pal_sorted[pos] == key
    return np.where(hit, id_sorted[pos], -1).astype(np.int32), hit


def read_mask(path: str | Path, record: str | None = None, field: str = "mask",
              colors: Optional[dict[int, tuple[int, int, int]]] = None) -> np.ndarray:
    """Read a class-id mask as ``(H, W)`` int32.

    Accepted: a single-channel 8/16-bit PNG (the value is the id); a palette ("P" mode) PNG, read as
    its palette INDICES (YCOR, many label tools), never through its colours; an RGB mask whose three
    channels are equal; and, with ``colors`` (``{id: (r, g, b)}``, a colour table), an RGB colour
    mask mapped by exact colour match (a colour not in the table is an error naming it).

    Raises:
        OffroadError: missing or undecodable file, a colour mask without a colour table, unknown colours.
    """
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    try:
        with Image.open(path) as im:
            if im.mode == "P":  # palette image: the index is the class id
                m = np.asarray(im)
            elif im.mode in ("I;16", "I;16B", "I;16L", "I"):
                m = np.asarray(im).astype(np.int64)
            else:
                m = np.asarray(im.convert("RGB") if im.mode not in ("L", "RGB") else im)
    except Exception as exc:
        raise fail(f"cannot decode mask {path} ({_first_line(exc)})", None, record, field) from None
    if m.ndim == 3 and colors:
        ids, hit = lookup_colors(m, np.asarray(list(colors.values())), np.asarray(list(colors.keys())))
        if not hit.all():
            c = m[..., :3][~hit][0]
            raise fail(f"mask {path}: colour RGB({int(c[0])}, {int(c[1])}, {int(c[2])}) is not in the colour table "
                       f"({int((~hit).sum())} pixels)", None, record, field)
        m = ids
    elif m.ndim == 3 and m.shape[2] in (3, 4) and np.all(m[..., 0:1] == m[..., :3]):
        m = m[..., 0]
    if m.ndim != 2:
        raise fail(f"mask {path} has shape {m.shape}: a colour mask needs a colour table (class colours) to be "
                   f"read as class ids", None, record, field)
    return m.astype(np.int32)


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            block = fh.read(chunk)
            if not block:
                break
            h.update(block)
    return h.hexdigest()
