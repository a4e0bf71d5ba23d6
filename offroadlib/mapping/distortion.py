"""Lens distortion of normalised image coordinates (the ``z = 1`` plane of the camera frame), ``(N, 2) -> (N, 2)``.

Three models, named as ROS's ``CameraInfo.distortion_model`` names them:

- ``plumb_bob``: OpenCV's Brown-Conrady model, ``[k1, k2, p1, p2, k3]``;
- ``rational_polynomial``: the same with the radial factor divided by ``1 + k4 r^2 + k5 r^4 + k6 r^6``,
  ``[k1, k2, p1, p2, k3, k4, k5, k6]`` (OpenCV's order);
- ``equidistant``: the fisheye model of OpenCV's ``cv::fisheye`` (Kannala-Brandt), ``[k1, k2, k3, k4]``: a ray at
  angle ``theta`` from the optical axis lands at radius ``theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
  k4 theta^8)``. All zeros is the ideal equidistant lens, not a pinhole, so its coefficients are always kept.

Pixels ``(u, v) = K (x_d, y_d, 1)``; :mod:`offroadlib.mapping.geometry` applies ``K``.

Examples:
    >>> import numpy as np
    >>> xy = np.array([[0.3, -0.2]])
    >>> d = np.array([0.05, -0.01, 0.002, 0.0])
    >>> bool(np.allclose(undistort_normalized(distort_normalized(xy, d, "equidistant"), d, "equidistant"), xy))
    True
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..data.records import DISTORTION_COEFFICIENTS

__all__ = ["MODELS", "check_distortion", "distort_normalized", "undistort_normalized"]

MODELS = tuple(DISTORTION_COEFFICIENTS)
_MAX_THETA = np.pi / 2 - 1e-3  # rays at 90 degrees and beyond have no point on the z = 1 plane


def check_distortion(d, model: Optional[str]) -> tuple[Optional[np.ndarray], str]:
    """Coefficients as the projection uses them, and the model: ``(array or None, model)``.

    ``model`` None reads 4 or 5 values as plumb-bob and 8 as rational. Plumb-bob is padded to 5; 8 rational values
    with ``k4 = k5 = k6 = 0`` become plumb-bob; an all-zero pinhole distortion is None (no distortion).

    Raises:
        ValueError: an unknown model, or a count that does not fit it.
    """
    if d is None:
        if model == "equidistant":
            raise ValueError("the equidistant (fisheye) model needs its 4 coefficients [k1, k2, k3, k4]")
        return None, model or "plumb_bob"
    d = np.asarray(d, dtype=np.float64).ravel()
    if model is None and d.size not in (4, 5, 8):
        raise ValueError(f"distortion: expected 4 or 5 plumb-bob or 8 rational-polynomial coefficients (or, with "
                         f"distortion_model equidistant, 4 fisheye ones), got {d.size}")
    model = model or ("rational_polynomial" if d.size == 8 else "plumb_bob")
    want = DISTORTION_COEFFICIENTS.get(model)
    if want is None:
        raise ValueError(f"distortion model '{model}' is not one of {', '.join(MODELS)}")
    if d.size not in want or not np.all(np.isfinite(d)):
        raise ValueError(f"distortion: the {model} model takes {' or '.join(map(str, want))} finite coefficients, "
                         f"got {d.size}")
    if model == "equidistant":
        return d, model
    if model == "rational_polynomial" and not np.any(d[5:]):
        d, model = d[:5], "plumb_bob"
    if not np.any(d):
        return None, model
    return (np.concatenate([d, np.zeros(5 - d.size)]) if d.size < 5 else d), model


def _radial(r2: np.ndarray, d: np.ndarray) -> np.ndarray:
    """OpenCV's radial factor ``1 + k1 r2 + k2 r2^2 + k3 r2^3`` (over ``1 + k4 r2 + k5 r2^2 + k6 r2^3``: 8 values)."""
    num = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))
    return num / (1 + r2 * (d[5] + r2 * (d[6] + r2 * d[7]))) if len(d) == 8 else num


def _theta_poly(t: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The fisheye radius ``theta_d(theta)`` and its derivative."""
    t2 = t * t
    f = t * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    df = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
    return f, df


def distort_normalized(xy: np.ndarray, dist: Optional[np.ndarray], model: str = "plumb_bob") -> np.ndarray:
    """Distortion of normalised coordinates ``(N, 2)`` -> ``(N, 2)`` (the module's three models)."""
    if dist is None:
        return xy
    if model == "equidistant":
        r = np.hypot(xy[:, 0], xy[:, 1])
        td, _ = _theta_poly(np.arctan(r), dist)
        scale = np.divide(td, r, out=np.ones_like(r), where=r > 1e-12)
        return xy * scale[:, None]
    p1, p2 = dist[2], dist[3]
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = _radial(r2, dist)
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def undistort_normalized(xy_d: np.ndarray, dist: Optional[np.ndarray], model: str = "plumb_bob",
                         iterations: int = 20) -> np.ndarray:
    """Invert :func:`distort_normalized` (vectorised, ``(N, 2)``): fixed-point iteration for the pinhole models,
    Newton's method on the ray angle for the fisheye one (angles clamped below 90 degrees)."""
    if dist is None:
        return xy_d
    if model == "equidistant":
        td = np.hypot(xy_d[:, 0], xy_d[:, 1])
        t = np.minimum(td, _MAX_THETA)
        for _ in range(iterations):
            f, df = _theta_poly(t, dist)
            t = np.clip(t - (f - td) / np.where(np.abs(df) > 1e-12, df, 1e-12), 0.0, _MAX_THETA)
        scale = np.divide(np.tan(t), td, out=np.ones_like(td), where=td > 1e-12)
        return xy_d * scale[:, None]
    p1, p2 = dist[2], dist[3]
    x, y = xy_d[:, 0].copy(), xy_d[:, 1].copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = _radial(r2, dist)
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (xy_d[:, 0] - dx) / radial
        y = (xy_d[:, 1] - dy) / radial
    return np.stack([x, y], axis=1)
