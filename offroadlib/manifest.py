"""Data manifests: one schema for synthetic and real off-road data.

A manifest is a YAML file (see ``data_manifests/``). Paths inside it are relative to the manifest's
folder and may not leave it. Loading validates everything and raises one
:class:`~offroadlib.errors.OffroadError` naming the file, the frame and the field.

Schema (version 1)::

    version: 1
    dataset: synthetic            # free text: synthetic, rugd, rellis3d, orfd, folder, ...
    subset: A                     # optional
    calibration:
      image_size: [640, 360]      # [W, H] of every frame
      K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]      # optional (no projection without it)
      distortion: [k1, k2, p1, p2, k3]              # optional, plumb-bob
      camera_from_vehicle: 4x4    # optional, rigid
      lidar_from_vehicle: 4x4     # optional, rigid
    classes:                      # optional: the ground-truth class table
      - {id: 0, name: paved_road, color: [128, 128, 128]}
    ignore_ids: [255]             # optional: mask ids never scored (void, sky, ...)
    ground_truth_map:             # optional: top-down class map of the world (uint8/16 PNG of ids)
      path: gt_map.png
      origin: [x0, y0]            # world x, y of the corner of cell (row 0, col 0)
      resolution: 0.1             # metres per cell; row index grows with y, column with x
    frames:
      - id: "000000"
        image: images/000000.png
        timestamp: 0.0            # optional, seconds
        sequence: seq0            # optional (splits by sequence, never by frame)
        split: train              # optional: train | val | test (choices read val, scores read test)
        pose: {matrix: 4x4}       # optional world_from_vehicle, or {position: [x,y,z], quaternion: [w,x,y,z]}
        lidar: lidar/000000.bin   # optional: .bin (float32 x y z i), .npy (N,3+), .ply, .pcd; LiDAR frame
        lidar_labels: lidar/000000.label   # optional: .label (uint32, low 16 bits) or .npy (N,)
        mask: masks/000000.png    # optional ground-truth class ids (evaluation only)
        depth: {path: depth/000000.png, scale: 256.0}   # optional per-pixel range, metres = value/scale
        anchors:                  # optional; label ids mean something only within this frame
          - {box: [x, y, w, h], label: 0}
        source: images/a.png      # optional: the file the frame was imported from (below the imported
                                  # folder), so annotations made on the original folder match it

Frame conventions (see :mod:`offroadlib.geometry`): vehicle and LiDAR frames x forward, y left,
z up; camera frame x right, y down, z forward (OpenCV); ``a_from_b`` maps points from frame b to a.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import OffroadError, fail
from .io import read_image, read_mask, read_yaml, sha256_file, write_yaml
from .transforms import check_rigid, pose_matrix

__all__ = [
    "ClassInfo", "Calibration", "Pose", "Anchor", "Depth", "Frame", "GroundTruthMap", "Manifest",
    "load_manifest", "save_manifest", "LIDAR_SUFFIXES", "read_lidar", "read_lidar_labels",
]

LIDAR_SUFFIXES = (".bin", ".npy", ".ply", ".pcd")
LABEL_SUFFIXES = (".label", ".npy")
QUAT_TOL = 1e-3


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False, validate_assignment=False)


class ClassInfo(_Model):
    id: int = Field(ge=0)
    name: str
    color: tuple[int, int, int]

    @field_validator("color")
    @classmethod
    def _color(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        if not all(0 <= c <= 255 for c in v):
            raise ValueError(f"colour components must be 0..255, got {list(v)}")
        return v


class Calibration(_Model):
    image_size: tuple[int, int]
    K: Optional[list[list[float]]] = None
    distortion: Optional[list[float]] = None
    camera_from_vehicle: Optional[list[list[float]]] = None
    lidar_from_vehicle: Optional[list[list[float]]] = None

    @field_validator("image_size")
    @classmethod
    def _size(cls, v: tuple[int, int]) -> tuple[int, int]:
        if v[0] <= 0 or v[1] <= 0:
            raise ValueError(f"image_size must be positive [W, H], got {list(v)}")
        return v

    @field_validator("K")
    @classmethod
    def _k(cls, v: Optional[list[list[float]]]) -> Optional[list[list[float]]]:
        if v is None:
            return v
        a = np.asarray(v, dtype=float)
        if a.shape != (3, 3) or not np.all(np.isfinite(a)):
            raise ValueError(f"K must be a finite 3x3 matrix, got shape {a.shape}")
        if a[0, 0] <= 0 or a[1, 1] <= 0 or not np.allclose(a[2], [0, 0, 1]) or a[1, 0] != 0:
            raise ValueError("K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        return v

    @field_validator("distortion")
    @classmethod
    def _dist(cls, v: Optional[list[float]]) -> Optional[list[float]]:
        if v is None:
            return v
        if len(v) not in (4, 5) or not np.all(np.isfinite(v)):
            raise ValueError(f"distortion must be 4 or 5 finite plumb-bob coefficients [k1, k2, p1, p2, k3], got {v}")
        return list(v) + [0.0] * (5 - len(v))

    @field_validator("camera_from_vehicle", "lidar_from_vehicle")
    @classmethod
    def _rigid(cls, v: Optional[list[list[float]]], info: Any) -> Optional[list[list[float]]]:
        if v is not None:
            check_rigid(v, info.field_name)
        return v

    @property
    def width(self) -> int:
        return int(self.image_size[0])

    @property
    def height(self) -> int:
        return int(self.image_size[1])

    def K_array(self) -> np.ndarray:
        """Intrinsics ``(3, 3)`` float64 (raises if absent)."""
        if self.K is None:
            raise OffroadError("calibration has no intrinsics K")
        return np.asarray(self.K, dtype=np.float64)

    def transform(self, name: str) -> np.ndarray:
        """``camera_from_vehicle`` or ``lidar_from_vehicle`` as ``(4, 4)`` float64 (raises if absent)."""
        v = getattr(self, name)
        if v is None:
            raise OffroadError(f"calibration has no {name}")
        return np.asarray(v, dtype=np.float64)


class Pose(_Model):
    """Vehicle pose in the world (world_from_vehicle): a 4x4 matrix or position + unit quaternion [w, x, y, z]."""

    matrix: Optional[list[list[float]]] = None
    position: Optional[tuple[float, float, float]] = None
    quaternion: Optional[tuple[float, float, float, float]] = None

    @model_validator(mode="after")
    def _one_form(self) -> "Pose":
        if self.matrix is not None:
            if self.position is not None or self.quaternion is not None:
                raise ValueError("give either 'matrix' or 'position' + 'quaternion', not both")
            check_rigid(self.matrix, "pose matrix")
        else:
            if self.position is None or self.quaternion is None:
                raise ValueError("pose needs 'matrix' or both 'position' and 'quaternion'")
            if not np.all(np.isfinite(self.position)):
                raise ValueError(f"pose position has non-finite entries: {list(self.position)}")
            q = np.asarray(self.quaternion, dtype=float)
            if not np.all(np.isfinite(q)):
                raise ValueError(f"quaternion has non-finite entries: {q.tolist()}")
            n = float(np.linalg.norm(q))
            if abs(n - 1.0) > QUAT_TOL:
                raise ValueError(f"quaternion [w, x, y, z] must be unit, has norm {n:.6f}")
        return self

    def as_matrix(self) -> np.ndarray:
        """world_from_vehicle ``(4, 4)`` float64."""
        if self.matrix is not None:
            return np.asarray(self.matrix, dtype=np.float64)
        return pose_matrix(self.position, self.quaternion)


class Anchor(_Model):
    box: tuple[float, float, float, float]
    label: int

    @field_validator("box")
    @classmethod
    def _box(cls, v: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        if not np.all(np.isfinite(v)):
            raise ValueError(f"box [x, y, w, h] has non-finite entries: {list(v)}")
        if v[2] <= 0 or v[3] <= 0:
            raise ValueError(f"box [x, y, w, h] must have positive width and height, got {list(v)}")
        return v


class Depth(_Model):
    path: str
    scale: float = Field(default=256.0, gt=0, allow_inf_nan=False)


class Frame(_Model):
    id: str
    image: str
    timestamp: Optional[float] = Field(default=None, allow_inf_nan=False)
    sequence: Optional[str] = None
    split: Optional[Literal["train", "val", "test"]] = None
    pose: Optional[Pose] = None
    lidar: Optional[str] = None
    lidar_labels: Optional[str] = None
    mask: Optional[str] = None
    depth: Optional[Depth] = None
    anchors: list[Anchor] = Field(default_factory=list)
    source: Optional[str] = None  # original file (path below the imported folder) or bag record; matched by annotations

    @field_validator("id", mode="before")
    @classmethod
    def _id(cls, v: Any) -> Any:
        if isinstance(v, int) and not isinstance(v, bool):
            return str(v)
        return v

    @field_validator("lidar")
    @classmethod
    def _lidar(cls, v: Optional[str]) -> Optional[str]:
        if v is not None and Path(v).suffix.lower() not in LIDAR_SUFFIXES:
            raise ValueError(f"unknown LiDAR format '{Path(v).suffix}' (known: {', '.join(LIDAR_SUFFIXES)})")
        return v

    @field_validator("lidar_labels")
    @classmethod
    def _labels(cls, v: Optional[str]) -> Optional[str]:
        if v is not None and Path(v).suffix.lower() not in LABEL_SUFFIXES:
            raise ValueError(f"unknown LiDAR label format '{Path(v).suffix}' (known: {', '.join(LABEL_SUFFIXES)})")
        return v

    # --- derived views -------------------------------------------------------------------------
    def anchor_boxes(self) -> np.ndarray:
        """Anchor boxes ``(N, 4)`` float32 as ``[x, y, w, h]`` pixels."""
        return np.asarray([a.box for a in self.anchors], dtype=np.float32).reshape(-1, 4)

    def anchor_labels(self) -> np.ndarray:
        """Anchor labels ``(N,)`` int64 (meaningful only within this frame)."""
        return np.asarray([a.label for a in self.anchors], dtype=np.int64)

    def usable_for_training(self) -> bool:
        """True when the frame's anchors carry at least two labels (so negatives exist)."""
        return len(set(a.label for a in self.anchors)) >= 2


class GroundTruthMap(_Model):
    path: str
    origin: tuple[float, float]
    resolution: float = Field(gt=0, allow_inf_nan=False)

    @field_validator("origin")
    @classmethod
    def _origin(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not np.all(np.isfinite(v)):
            raise ValueError(f"origin [x0, y0] has non-finite entries: {list(v)}")
        return v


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
def read_lidar(path: Path, record: Optional[str] = None) -> np.ndarray:
    """Read a scan as ``(N, 4)`` float32 ``x y z intensity`` (intensity 0 where the format has none)."""
    field = "lidar"
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    suf = path.suffix.lower()
    if suf == ".bin":
        size = path.stat().st_size
        if size % 16:
            raise fail(f"{path} is {size} bytes, not a multiple of 16 (float32 x y z intensity)", None, record, field)
        pts = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    elif suf == ".npy":
        try:
            a = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise fail(f"cannot read {path} ({type(exc).__name__}: {exc})", None, record, field) from None
        if a.ndim != 2 or a.shape[1] < 3:
            raise fail(f"{path} has shape {a.shape}, expected (N, 3+)", None, record, field)
        pts = np.zeros((a.shape[0], 4), np.float32)
        pts[:, : min(4, a.shape[1])] = a[:, :4]
    elif suf in (".ply", ".pcd"):
        import open3d as o3d

        pc = o3d.io.read_point_cloud(str(path))
        xyz = np.asarray(pc.points, dtype=np.float32)
        if xyz.shape[0] == 0 and path.stat().st_size > 0:
            raise fail(f"open3d read no points from {path}", None, record, field)
        pts = np.zeros((xyz.shape[0], 4), np.float32)
        pts[:, :3] = xyz
        if pc.has_colors():
            pts[:, 3] = np.asarray(pc.colors)[:, 0]
    else:
        raise fail(f"unknown LiDAR format '{suf}'", None, record, field)
    if not np.all(np.isfinite(pts[:, :3])):
        bad = int((~np.isfinite(pts[:, :3]).all(1)).sum())
        raise fail(f"{path} has {bad} points with non-finite coordinates", None, record, field)
    return pts


def read_lidar_labels(path: Path, record: Optional[str] = None) -> np.ndarray:
    """Read per-point labels ``(N,)`` int32 (``.label``: uint32, low 16 bits are the class)."""
    field = "lidar_labels"
    if not path.is_file():
        raise fail(f"file not found: {path}", None, record, field)
    if path.suffix.lower() == ".label":
        size = path.stat().st_size
        if size % 4:
            raise fail(f"{path} is {size} bytes, not a multiple of 4 (uint32)", None, record, field)
        return (np.fromfile(path, dtype=np.uint32) & 0xFFFF).astype(np.int32)
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise fail(f"cannot read {path} ({type(exc).__name__}: {exc})", None, record, field) from None
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
        raise fail(f"{path} must hold (N,) integers, has {a.dtype} {a.shape}", None, record, field)
    return a.astype(np.int32)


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
