"""Sensor rig and vehicle trajectory of the synthetic drive.

Vehicle frame: x forward, y left, z up, origin on the ground under the vehicle centre. The camera sits
1.6 m up, 0.8 m ahead, pitched down 6 degrees; the LiDAR 1.9 m up above the centre. The vehicle drives
along the road centreline about 1 m per frame; its 6-DoF pose follows the terrain (pitch and roll from
the heights under its four wheels).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .world import World

__all__ = ["intrinsics", "camera_from_vehicle", "lidar_from_vehicle", "trajectory", "rotation"]

CAMERA_HEIGHT = 1.6
CAMERA_PITCH_DEG = 6.0
LIDAR_HEIGHT = 1.9
HFOV_DEG = 80.0
WHEELBASE, TRACK = 2.6, 1.6


def intrinsics(width: int, height: int, hfov_deg: float = HFOV_DEG) -> np.ndarray:
    """Pinhole ``K`` ``(3, 3)`` with square pixels and the principal point at the image centre.

    Examples:
        >>> K = intrinsics(640, 360)
        >>> round(float(K[0, 0]), 1), float(K[0, 2]), float(K[1, 2])
        (381.4, 319.5, 179.5)
    """
    f = (width / 2.0) / np.tan(np.deg2rad(hfov_deg) / 2.0)
    return np.array([[f, 0, (width - 1) / 2.0], [0, f, (height - 1) / 2.0], [0, 0, 1]], np.float64)


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` ``(3, 3)``; positive pitch turns x (forward) towards -z (down)."""
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def camera_from_vehicle(height: float = CAMERA_HEIGHT, pitch_deg: float = CAMERA_PITCH_DEG,
                        forward: float = 0.8) -> np.ndarray:
    """``camera_from_vehicle`` ``(4, 4)``: camera x right, y down, z forward, pitched down ``pitch_deg``."""
    axes = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], np.float64)   # columns: camera x, y, z in vehicle
    vehicle_from_camera = np.eye(4)
    vehicle_from_camera[:3, :3] = rotation(0.0, np.deg2rad(pitch_deg), 0.0) @ axes
    vehicle_from_camera[:3, 3] = [forward, 0.0, height]
    return np.linalg.inv(vehicle_from_camera) + 0.0  # + 0.0 turns -0.0 into 0.0


def lidar_from_vehicle(height: float = LIDAR_HEIGHT) -> np.ndarray:
    """``lidar_from_vehicle`` ``(4, 4)``: LiDAR axes parallel to the vehicle's, ``height`` m up."""
    m = np.eye(4)
    m[2, 3] = -height
    return m


def trajectory(world: World, frames: int, rng: np.random.Generator, step: float = 1.0) -> np.ndarray:
    """``world_from_vehicle`` poses ``(F, 4, 4)`` along the road centreline, about ``step`` m apart.

    A small smooth lateral offset (within the lane) and step jitter make it a drive, not a rail.
    """
    cx, cy = world.centre_x, world.centre_y
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(cx), np.diff(cy)))])
    arc -= np.interp(0.0, cx, arc)
    steps = step * (1 + 0.05 * rng.standard_normal(frames))
    s = np.concatenate([[0.0], np.cumsum(steps[1:])])
    x = np.interp(s, arc, cx)
    yc = np.interp(x, cx, cy)
    eps = 0.5
    heading = np.arctan2(np.interp(x + eps, cx, cy) - np.interp(x - eps, cx, cy), 2 * eps)
    lateral = 0.25 * world.style.road_half_width * np.tanh(
        ndimage.gaussian_filter1d(rng.standard_normal(frames + 40), 8)[20:20 + frames] * 6)
    px = x - np.sin(heading) * lateral
    py = yc + np.cos(heading) * lateral
    ch, sh = np.cos(heading), np.sin(heading)
    # wheel contacts: front/rear along the heading, left/right across it
    fwd = np.stack([ch, sh], 1)
    left = np.stack([-sh, ch], 1)
    pos = np.stack([px, py], 1)

    def z_at(off_f: float, off_l: float) -> np.ndarray:
        q = pos + off_f * fwd + off_l * left
        return world.height_at(q[:, 0], q[:, 1], grid=world.ground)

    zf = 0.5 * (z_at(WHEELBASE / 2, TRACK / 2) + z_at(WHEELBASE / 2, -TRACK / 2))
    zr = 0.5 * (z_at(-WHEELBASE / 2, TRACK / 2) + z_at(-WHEELBASE / 2, -TRACK / 2))
    zl = 0.5 * (z_at(WHEELBASE / 2, TRACK / 2) + z_at(-WHEELBASE / 2, TRACK / 2))
    zrt = 0.5 * (z_at(WHEELBASE / 2, -TRACK / 2) + z_at(-WHEELBASE / 2, -TRACK / 2))
    pitch = -np.arctan2(zf - zr, WHEELBASE)
    roll = np.arctan2(zl - zrt, TRACK)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    for i in range(frames):  # one 3x3 per frame (frames, not pixels)
        poses[i, :3, :3] = rotation(heading[i], pitch[i], roll[i])
    poses[:, 0, 3], poses[:, 1, 3], poses[:, 2, 3] = px, py, 0.25 * (zf + zr + zl + zrt)
    return poses
