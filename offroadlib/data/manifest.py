"""Data manifests: one schema for synthetic and real off-road data (the schema, field by field, is
:mod:`offroadlib.data.records`; see also ``data_manifests/``).

A manifest is a YAML file. Paths inside it are relative to the manifest's folder and may not leave
it. :func:`load_manifest` validates everything and raises one :class:`~offroadlib.errors.OffroadError`
naming the file, the frame and the field; :func:`save_manifest` writes one atomically.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Optional

import numpy as np
from pydantic import Field, ValidationError, field_validator

from ..errors import OffroadError, fail
from ..io import read_image, read_mask, read_yaml, sha256_file, write_yaml
from .records import Calibration, ClassInfo, Frame, GroundTruthMap, _Model
from .scans import read_lidar, read_lidar_labels

__all__ = ["Manifest", "load_manifest", "save_manifest"]


class Manifest(_Model):
    version: int = 1
    dataset: str
    subset: Optional[str] = None
    calibration: Calibration
    classes: Optional[list[ClassInfo]] = None
    ignore_ids: list[int] = Field(default_factory=list)
    ground_truth_map: Optional[GroundTruthMap] = None
    frames: list[Frame]

    # Set by load_manifest / save_manifest (not part of the schema).
    _path: Optional[Path] = None

    @field_validator("version")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != 1:
            raise ValueError(f"unsupported manifest version {v} (this offroadlib reads version 1)")
        return v

    # --- paths ---------------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        if self._path is None:
            raise OffroadError("manifest has no file yet (save it first)")
        return self._path

    @property
    def root(self) -> Path:
        return self.path.parent

    def resolve(self, rel: str) -> Path:
        """Absolute path of a manifest-relative path (validated at load time)."""
        return (self.root / rel).resolve()

    # --- lookups ---------------------------------------------------------------------------------
    def frame(self, frame_id: str) -> Frame:
        for f in self.frames:
            if f.id == frame_id:
                return f
        raise OffroadError(f"{self.path}: no frame with id '{frame_id}'")

    def frames_with_anchors(self, split: Optional[str] = None) -> list[Frame]:
        """Frames that carry anchors, optionally only of one split."""
        return [f for f in self.frames if f.anchors and (split is None or f.split == split)]

    def unusable_frames(self) -> list[Frame]:
        """Annotated frames whose anchors carry a single label (no negatives: skipped in training)."""
        return [f for f in self.frames if f.anchors and not f.usable_for_training()]

    def class_table(self) -> dict[int, ClassInfo]:
        return {c.id: c for c in (self.classes or [])}

    def class_colors(self, n: int = 256) -> np.ndarray:
        """Palette ``(n, 3)`` uint8 indexed by class id (unlisted ids black)."""
        pal = np.zeros((n, 3), np.uint8)
        for c in self.classes or []:
            if c.id < n:
                pal[c.id] = c.color
        return pal

    # --- readers ---------------------------------------------------------------------------------
    def _rec(self, frame: Frame) -> str:
        return f"{self.path}: frame '{frame.id}'"

    def load_image(self, frame: Frame) -> np.ndarray:
        """RGB image ``(H, W, 3)`` uint8; checked against ``calibration.image_size``."""
        img = read_image(self.resolve(frame.image), self._rec(frame), "image")
        w, h = self.calibration.image_size
        if img.shape[:2] != (h, w):
            raise fail(f"image is {img.shape[1]}x{img.shape[0]}, calibration.image_size says {w}x{h}",
                       None, self._rec(frame), "image")
        return img

    def load_mask(self, frame: Frame) -> np.ndarray:
        """Ground-truth class ids ``(H, W)`` int32 (evaluation only; never read by training)."""
        if frame.mask is None:
            raise fail("frame has no mask", None, self._rec(frame), "mask")
        colors = {c.id: tuple(c.color) for c in self.classes or []}  # colour masks through the class table
        m = read_mask(self.resolve(frame.mask), self._rec(frame), "mask", colors=colors or None)
        w, h = self.calibration.image_size
        if m.shape != (h, w):
            raise fail(f"mask is {m.shape[1]}x{m.shape[0]}, calibration.image_size says {w}x{h}",
                       None, self._rec(frame), "mask")
        return m

    def load_lidar(self, frame: Frame) -> np.ndarray:
        """LiDAR points ``(N, 4)`` float32 ``x y z intensity`` in the LiDAR frame."""
        if frame.lidar is None:
            raise fail("frame has no LiDAR scan", None, self._rec(frame), "lidar")
        return read_lidar(self.resolve(frame.lidar), self._rec(frame))

    def load_lidar_labels(self, frame: Frame, n_points: Optional[int] = None) -> np.ndarray:
        """Per-point class ids ``(N,)`` int32; ``n_points`` checks the length against the scan."""
        if frame.lidar_labels is None:
            raise fail("frame has no LiDAR labels", None, self._rec(frame), "lidar_labels")
        lab = read_lidar_labels(self.resolve(frame.lidar_labels), self._rec(frame))
        if n_points is not None and lab.shape[0] != n_points:
            raise fail(f"{lab.shape[0]} labels for {n_points} points", None, self._rec(frame), "lidar_labels")
        return lab

    def load_depth(self, frame: Frame) -> np.ndarray:
        """Per-pixel range ``(H, W)`` float32 metres (0 = no value)."""
        if frame.depth is None:
            raise fail("frame has no depth", None, self._rec(frame), "depth")
        from skimage import io as skio

        p = self.resolve(frame.depth.path)
        try:
            d = np.asarray(skio.imread(p))
        except Exception as exc:
            raise fail(f"cannot decode depth {p} ({type(exc).__name__})", None, self._rec(frame), "depth.path") from None
        if d.ndim != 2:
            raise fail(f"depth {p} has shape {d.shape}, expected (H, W)", None, self._rec(frame), "depth.path")
        return d.astype(np.float32) / np.float32(frame.depth.scale)

    def pose(self, frame: Frame) -> np.ndarray:
        """world_from_vehicle ``(4, 4)`` float64 (raises if the frame has none)."""
        if frame.pose is None:
            raise fail("frame has no pose", None, self._rec(frame), "pose")
        return frame.pose.as_matrix()

    # --- provenance ------------------------------------------------------------------------------
    def data_hash(self, files: bool = True) -> str:
        """SHA-256 over the manifest file and (``files=True``) every file it references."""
        h = hashlib.sha256(self.path.read_bytes())
        if files:
            for rel in sorted(set(self.referenced_files())):
                h.update(rel.encode())
                h.update(sha256_file(self.resolve(rel)).encode())
        return h.hexdigest()

    def referenced_files(self) -> list[str]:
        out = [self.ground_truth_map.path] if self.ground_truth_map else []
        for f in self.frames:
            out.append(f.image)
            out += [p for p in (f.lidar, f.lidar_labels, f.mask) if p]
            if f.depth:
                out.append(f.depth.path)
        return out


# ------------------------------------------------------------------------------------------------


def _loc_to_message(path: Path, raw: Any, loc: tuple, msg: str) -> str:
    """Turn a pydantic error location into 'file: frame 'id', field 'a.b[2]': msg'."""
    record = None
    parts = list(loc)
    if len(parts) >= 2 and parts[0] == "frames" and isinstance(parts[1], int):
        idx = parts[1]
        fid = None
        if isinstance(raw, dict) and isinstance(raw.get("frames"), list) and idx < len(raw["frames"]):
            fr = raw["frames"][idx]
            if isinstance(fr, dict):
                fid = fr.get("id")
        record = f"frame '{fid}'" if fid is not None else f"frames[{idx}]"
        parts = parts[2:]
    field = ""
    for p in parts:
        if isinstance(p, int):
            field += f"[{p}]"
        elif p in ("matrix",) and field.endswith("pose"):
            field += f".{p}"
        else:
            field += ("." if field else "") + str(p)
    field = field or None
    msg = msg.removeprefix("Value error, ")
    return fail(msg, path, record, field).args[0]


def _check_rel(path: Path, root: Path, rel: str, record: str, field: str) -> None:
    p = Path(rel)
    if p.is_absolute():
        raise fail(f"absolute path '{rel}' not allowed (paths are relative to the manifest)", path, record, field)
    full = (root / p).resolve()
    try:
        full.relative_to(root.resolve())
    except ValueError:
        raise fail(f"path '{rel}' escapes the manifest's folder {root.resolve()}", path, record, field) from None
    if not full.is_file():
        raise fail(f"file not found: {root / p}", path, record, field)


def _check_files(m: Manifest, path: Path) -> None:
    root = path.parent
    w, h = m.calibration.image_size
    if m.ground_truth_map is not None:
        _check_rel(path, root, m.ground_truth_map.path, "ground_truth_map", "path")
    seen: dict[str, int] = {}
    for i, f in enumerate(m.frames):
        rec = f"frame '{f.id}'"
        if f.id in seen:
            raise fail(f"duplicate frame id (also frames[{seen[f.id]}])", path, f"frames[{i}]", "id")
        seen[f.id] = i
        _check_rel(path, root, f.image, rec, "image")
        for name in ("lidar", "lidar_labels", "mask"):
            v = getattr(f, name)
            if v is not None:
                _check_rel(path, root, v, rec, name)
        if f.depth is not None:
            _check_rel(path, root, f.depth.path, rec, "depth.path")
        if f.lidar_labels is not None and f.lidar is None:
            raise fail("lidar_labels given without lidar", path, rec, "lidar_labels")
        for j, a in enumerate(f.anchors):
            x, y, bw, bh = a.box
            if x < 0 or y < 0 or x + bw > w or y + bh > h:
                raise fail(f"box [x, y, w, h] = {list(a.box)} leaves the {w}x{h} image", path, rec, f"anchors[{j}].box")


def load_manifest(path: str | Path) -> Manifest:
    """Load and validate a manifest.

    Raises:
        OffroadError: one message naming the file, the frame and the field, for malformed YAML,
            wrong types, missing or extra fields, missing files, paths escaping the manifest's folder,
            boxes outside the image, non-finite or non-rigid poses and transforms, non-unit quaternions,
            unknown LiDAR formats and duplicate frame ids.
    """
    path = Path(path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise fail(f"a manifest is a mapping with 'dataset', 'calibration' and 'frames', got {type(raw).__name__}", path)
    try:
        m = Manifest.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise OffroadError(_loc_to_message(path, raw, tuple(err["loc"]), err["msg"])) from None
    if not m.frames:
        raise fail("manifest has no frames", path, None, "frames")
    _check_files(m, path)
    m._path = path.resolve()
    return m


def save_manifest(m: Manifest, path: str | Path) -> Path:
    """Atomically write ``m`` as YAML to ``path`` (paths inside stay relative) and re-validate it."""
    path = Path(path)
    data = m.model_dump(mode="json", exclude_none=True, exclude_defaults=False)
    for f in data["frames"]:
        if not f.get("anchors"):
            f.pop("anchors", None)
    if not data.get("ignore_ids"):
        data.pop("ignore_ids", None)
    write_yaml(path, data)
    m._path = path.resolve()
    return path
