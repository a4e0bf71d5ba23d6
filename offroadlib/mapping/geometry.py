"""Rigid transforms, camera projection with lens distortion (:mod:`.distortion`: plumb-bob, rational, fisheye), and
back-projection.

One convention, used everywhere in offroadlib (also in ``docs/CONVENTIONS.md``):

- **vehicle** and **LiDAR** frames: x forward, y left, z up (REP-103).
- **camera** frame: x right, y down, z forward (OpenCV). Pixel ``(u, v) = (column, row)``; the
  centre of pixel column ``i``, row ``j`` is ``(u, v) = (i, j)``, as in OpenCV's ``K``.
- **world** frame: x, y horizontal, z up.
- ``a_from_b`` is a ``(4, 4)`` rigid transform with ``p_a = a_from_b @ p_b`` (homogeneous points).
  The manifest gives ``camera_from_vehicle``, ``lidar_from_vehicle`` and, per frame,
  ``world_from_vehicle``.
- Quaternions are ``[w, x, y, z]`` (scalar first). The rigid-transform helpers (quaternions,
  ``pose_matrix``, ``invert_transform``, ``transform_points``) are :mod:`offroadlib.data.transforms`.

Projection drops points explicitly: :func:`project_points` returns, besides the pixel coordinates,
a ``front`` mask (camera ``z > min_depth``) and an ``inside`` mask (nearest pixel within the image);
nothing is silently clipped.

Examples:
    >>> import numpy as np
    >>> cam = CameraModel(K=np.array([[100., 0, 50], [0, 100, 25], [0, 0, 1]]), width=100, height=50,
    ...                   camera_from_vehicle=camera_from_vehicle_looking_forward(height=1.5))
    >>> xyz, ok = backproject_ground(np.array([[50., 40.]]), cam)   # a pixel below the horizon
    >>> np.round(xyz, 3).tolist(), ok.tolist()
    ([[10.0, 0.0, 0.0]], [True])
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ..checks import check_shape
from ..data.transforms import affine, as_points, check_rigid, invert_transform, make_transform, transform_points
from .distortion import check_distortion, distort_normalized, undistort_normalized

__all__ = [
    "CameraModel", "camera_model", "camera_from_vehicle_looking_forward",
    "distort_normalized", "undistort_normalized", "project_points", "pixel_rays",
    "backproject_ground", "backproject_depth", "pixel_grid", "register_point_clouds", "sensor_poses",
]


# --- camera model --------------------------------------------------------------------------------
@dataclass
class CameraModel:
    """A camera with optional lens distortion, mounted on the vehicle.

    Attributes:
        K: intrinsics ``(3, 3)``; distortion: coefficients of ``distortion_model`` (``plumb_bob``, 4-5 values;
        ``rational_polynomial``, 8; ``equidistant``, 4: :mod:`.distortion`; None: no distortion and a pinhole);
        width, height: image size in pixels; camera_from_vehicle: ``(4, 4)``; lidar_from_vehicle: ``(4, 4)`` or None.
    """

    K: np.ndarray
    width: int
    height: int
    camera_from_vehicle: np.ndarray
    distortion: Optional[np.ndarray] = None
    lidar_from_vehicle: Optional[np.ndarray] = None
    distortion_model: Optional[str] = None

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=np.float64)
        check_shape(self.K, (3, 3), "K")
        self.camera_from_vehicle = check_rigid(self.camera_from_vehicle, "camera_from_vehicle")
        if self.lidar_from_vehicle is not None:
            self.lidar_from_vehicle = check_rigid(self.lidar_from_vehicle, "lidar_from_vehicle")
        self.distortion, self.distortion_model = check_distortion(self.distortion, self.distortion_model)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")

    @property
    def vehicle_from_camera(self) -> np.ndarray:
        return invert_transform(self.camera_from_vehicle)

    @property
    def camera_from_lidar(self) -> np.ndarray:
        """``camera_from_vehicle @ vehicle_from_lidar`` (raises if there is no LiDAR extrinsic)."""
        if self.lidar_from_vehicle is None:
            raise ValueError("camera model has no lidar_from_vehicle")
        return self.camera_from_vehicle @ invert_transform(self.lidar_from_vehicle)


def sensor_poses(calib: Any, world_from_vehicle: Any) -> dict[str, np.ndarray]:
    """World poses ``(4, 4)`` of the vehicle, the camera and (when calibrated) the LiDAR for one frame.

    Returns ``{"world_from_vehicle", "world_from_camera", "world_from_lidar"}`` (the last only with a
    ``lidar_from_vehicle``); ``calib`` is a manifest ``Calibration`` or a :class:`CameraModel`.
    """
    cam = camera_model(calib)
    wfv = check_rigid(world_from_vehicle, "world_from_vehicle")
    out = {"world_from_vehicle": wfv, "world_from_camera": wfv @ cam.vehicle_from_camera}
    if cam.lidar_from_vehicle is not None:
        out["world_from_lidar"] = wfv @ invert_transform(cam.lidar_from_vehicle)
    return out


def camera_model(calib: Any) -> CameraModel:
    """A :class:`CameraModel` from a manifest ``Calibration`` (or pass a CameraModel through).

    Raises:
        OffroadError: the calibration lacks ``K`` or ``camera_from_vehicle``.
    """
    if isinstance(calib, CameraModel):
        return calib
    lfv = calib.lidar_from_vehicle
    return CameraModel(K=calib.K_array(), width=calib.width, height=calib.height,
                       camera_from_vehicle=calib.transform("camera_from_vehicle"),
                       distortion=calib.distortion, distortion_model=calib.distortion_model,
                       lidar_from_vehicle=None if lfv is None else np.asarray(lfv, dtype=np.float64))


def camera_from_vehicle_looking_forward(height: float = 1.5, forward: float = 0.0,
                                        pitch_deg: float = 0.0) -> np.ndarray:
    """``camera_from_vehicle`` ``(4, 4)`` of a camera at ``(forward, 0, height)`` looking along +x.

    ``pitch_deg > 0`` tilts the optical axis down towards the ground.
    """
    base = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])   # camera_from_vehicle axes
    a = np.deg2rad(pitch_deg)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    r = tilt @ base
    return make_transform(r, -r @ np.array([forward, 0.0, height]))


# --- projection ----------------------------------------------------------------------------------
def project_points(points_cam: Any, cam: CameraModel, min_depth: float = 1e-3
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project camera-frame points ``(N, 3)`` to pixels.

    Returns:
        uv ``(N, 2)`` float64 (NaN for points not in front), front ``(N,)`` bool (``z > min_depth``),
        inside ``(N,)`` bool (in front and the nearest pixel centre lies in the image).
    """
    p = np.asarray(points_cam, dtype=np.float64)
    check_shape(p, ("N", 3), "points_cam")
    front = p[:, 2] > min_depth
    uv = np.full((p.shape[0], 2), np.nan)
    fold = np.zeros(p.shape[0], bool)
    if front.any():
        q = p[front]
        xy = q[:, :2] / q[:, 2:3]
        if cam.distortion is not None:
            # The distortion polynomial folds far-off-axis points back into the image: points beyond
            # the undistorted radius of the image corners (plus 5 %) cannot be in the image.
            fold[front] = np.hypot(xy[:, 0], xy[:, 1]) > 1.05 * _corner_radius(cam)
        xy = distort_normalized(xy, cam.distortion, cam.distortion_model)
        uv[front] = affine(cam.K[:2, :2], cam.K[:2, 2], xy)
    with np.errstate(invalid="ignore"):
        inside = front & ~fold & (uv[:, 0] >= -0.5) & (uv[:, 0] < cam.width - 0.5) \
            & (uv[:, 1] >= -0.5) & (uv[:, 1] < cam.height - 0.5)
    return uv, front, inside


def _corner_radius(cam: CameraModel) -> float:
    """Largest undistorted normalised radius of the four image corners."""
    c = np.array([[-0.5, -0.5], [cam.width - 0.5, -0.5], [-0.5, cam.height - 0.5],
                  [cam.width - 0.5, cam.height - 0.5]])
    r = pixel_rays(c, cam)
    return float(np.hypot(r[:, 0], r[:, 1]).max())


def pixel_grid(width: int, height: int, stride: int = 1, row_start: int = 0) -> np.ndarray:
    """Pixel centres ``(M, 2)`` ``(u, v)`` of a strided grid, rows from ``row_start`` down."""
    v, u = np.mgrid[row_start:height:stride, 0:width:stride]
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)


def pixel_rays(uv: Any, cam: CameraModel) -> np.ndarray:
    """Camera-frame rays ``(N, 3)`` with ``z = 1`` through pixels ``uv`` ``(N, 2)`` (distortion removed)."""
    uv = np.asarray(uv, dtype=np.float64)
    check_shape(uv, ("N", 2), "uv")
    kinv = np.linalg.inv(cam.K)
    xy = affine(kinv[:2, :2], kinv[:2, 2], uv)
    xy = undistort_normalized(xy, cam.distortion, cam.distortion_model)
    return np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)


def backproject_ground(uv: Any, cam: CameraModel, ground_z: float = 0.0, max_range: float = np.inf,
                       target_from_camera: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Intersect pixel rays with the plane ``z = ground_z`` of a z-up frame (flat-ground mode).

    Args:
        uv: pixels ``(N, 2)``; cam: :class:`CameraModel`; ground_z: plane height in the target frame;
        max_range: drop hits farther than this (horizontal distance from the camera, metres);
        target_from_camera: ``(4, 4)``, the frame of the plane and of the result; default
            ``cam.vehicle_from_camera`` (the vehicle's ground plane); pass ``world_from_vehicle @
            cam.vehicle_from_camera`` for a world plane.

    Returns:
        xyz ``(N, 3)`` in the target frame (NaN where invalid) and valid ``(N,)`` bool: the ray goes down
        and meets the plane in front of the camera within ``max_range`` (rays at or above the horizon dropped).
    """
    rays_c = pixel_rays(uv, cam)
    tfc = cam.vehicle_from_camera if target_from_camera is None else check_rigid(target_from_camera, "target_from_camera")
    d = affine(tfc[:3, :3], np.zeros(3), rays_c)
    o = tfc[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ground_z - o[2]) / d[:, 2]
        xyz = o + t[:, None] * d
    dist = np.hypot(xyz[:, 0] - o[0], xyz[:, 1] - o[1])
    valid = np.isfinite(t) & (t > 0) & (d[:, 2] < 0) & (dist <= max_range)
    xyz[~valid] = np.nan
    return xyz, valid


def backproject_depth(depth: Any, cam: CameraModel, kind: str = "z", stride: int = 1, row_start: int = 0,
                      target_from_camera: Optional[np.ndarray] = None, max_depth: float = np.inf
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a per-pixel depth image ``(H, W)`` metres (0 = none) to 3-D points.

    Args:
        kind: ``"z"`` (depth along the optical axis, as ORFD's LiDAR-projected depth) or ``"range"``
            (Euclidean distance from the camera centre).
        stride, row_start: sample every ``stride``-th pixel from row ``row_start``.
        target_from_camera: ``(4, 4)``; default ``cam.vehicle_from_camera`` (points in the vehicle frame).

    Returns:
        points ``(M, 3)`` float64 in the target frame and pixels ``(M, 2)`` int64 ``(u, v)`` of the
        ``M`` sampled pixels with a finite depth in ``(0, max_depth]``.
    """
    d = np.asarray(depth, dtype=np.float64)
    check_shape(d, (cam.height, cam.width), "depth")
    if kind not in ("z", "range"):
        raise ValueError(f"kind must be 'z' or 'range', got {kind!r}")
    uv = pixel_grid(cam.width, cam.height, stride, row_start)
    z = d[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    keep = np.isfinite(z) & (z > 0) & (z <= max_depth)
    uv, z = uv[keep], z[keep]
    rays = pixel_rays(uv, cam)
    if kind == "range":
        rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    p_cam = rays * z[:, None]
    t = cam.vehicle_from_camera if target_from_camera is None else target_from_camera
    return transform_points(t, p_cam), uv.astype(np.int64)


def register_point_clouds(source: Any, target: Any, voxel: float = 0.2, max_distance: float = 0.5,
                          init: Optional[np.ndarray] = None, iterations: int = 50) -> tuple[np.ndarray, float]:
    """Point-to-plane ICP (open3d): ``target_from_source`` ``(4, 4)`` aligning ``source (N, 3)`` to ``target (M, 3)``.

    For frames without poses (e.g. ORFD), chaining ``register_point_clouds(frame_i, frame_{i-1})``
    gives odometry. Both clouds are voxel-downsampled (``voxel`` m) and the target's normals estimated
    over ``3 * voxel``. Returns the transform and the fitness (inlier fraction within ``max_distance``).
    A scene that is only a plane leaves in-plane motion undetermined: check the fitness and the result.
    """
    import open3d as o3d

    def cloud(p: Any) -> Any:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(as_points(p)[:, :3]))
        return pc.voxel_down_sample(voxel)

    src, tgt = cloud(source), cloud(target)
    tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
    reg = o3d.pipelines.registration
    res = reg.registration_icp(src, tgt, max_distance, np.eye(4) if init is None else np.asarray(init, float),
                               reg.TransformationEstimationPointToPlane(),
                               reg.ICPConvergenceCriteria(max_iteration=iterations))
    return np.asarray(res.transformation).copy(), float(res.fitness)
