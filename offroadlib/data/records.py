"""The records of a data manifest (:class:`~offroadlib.data.manifest.Manifest` holds them): the
calibration, poses, anchors, frames and the ground-truth map, each validated by pydantic.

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
      distortion: [k1, k2, p1, p2, k3]              # optional, plumb-bob (or 8: rational, + k4, k5, k6)
      distortion_model: equidistant                 # optional: plumb_bob | rational_polynomial | equidistant
                                                    # (fisheye, distortion [k1, k2, k3, k4]); default from the count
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

Frame conventions (see :mod:`offroadlib.mapping.geometry`): vehicle and LiDAR frames x forward, y left,
z up; camera frame x right, y down, z forward (OpenCV); ``a_from_b`` maps points from frame b to a.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .scans import LABEL_SUFFIXES, LIDAR_SUFFIXES
from ..errors import OffroadError
from .transforms import check_rigid, pose_matrix

__all__ = ["ClassInfo", "Calibration", "Pose", "Anchor", "Depth", "Frame", "GroundTruthMap", "QUAT_TOL",
           "DISTORTION_COEFFICIENTS"]

QUAT_TOL = 1e-3
# how many coefficients each lens model takes (offroadlib.mapping.distortion applies them)
DISTORTION_COEFFICIENTS = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,)}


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
    distortion_model: Optional[Literal["plumb_bob", "rational_polynomial", "equidistant"]] = None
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
    def _dist_values(cls, v: Optional[list[float]]) -> Optional[list[float]]:
        if v is not None and (len(v) not in (4, 5, 8) or not np.all(np.isfinite(v))):
            raise ValueError("distortion must be 4 or 5 finite plumb-bob coefficients [k1, k2, p1, p2, k3], 8 of the "
                             f"rational polynomial [k1 ... k6], or 4 of the equidistant fisheye model, got {v}")
        return v

    @model_validator(mode="after")
    def _dist(self) -> "Calibration":
        v, model = self.distortion, self.distortion_model
        if v is None:
            if model == "equidistant":
                raise ValueError("distortion_model equidistant (fisheye) needs distortion: [k1, k2, k3, k4]")
            return self
        want = (4, 5, 8) if model is None else DISTORTION_COEFFICIENTS[model]
        if len(v) not in want or not np.all(np.isfinite(v)):
            raise ValueError(f"distortion must be {' or '.join(map(str, want))} finite coefficients of "
                             f"{model or 'plumb-bob [k1, k2, p1, p2, k3] or the rational polynomial [k1 ... k6]'}"
                             f", got {v}")
        if model != "equidistant" and len(v) == 4:
            self.distortion = list(v) + [0.0]
        return self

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
