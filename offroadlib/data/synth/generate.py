"""Write a synthetic dataset (images, masks, LiDAR, labels, anchors, ground-truth map) and its manifest.

Layout of ``out_dir``::

    manifest.yaml  gt_map.png  images/000000.png  masks/000000.png  depth/000000.png
    lidar/000000.bin  lidar/000000.label

Same arguments, same bytes: every random draw comes from ``numpy.random.default_rng([seed, ...])``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..annotate import simulate_anchors
from ...errors import fail
from ...io import write_bytes, write_png
from ..manifest import Manifest, load_manifest, save_manifest
from ..records import Anchor, Calibration, ClassInfo, Depth, Frame, GroundTruthMap, Pose
from . import rig
from .lidar_sim import simulate_scan
from .render import pixel_rays, render_frame, world_from_sensor
from .styles import CLASSES, SKY_ID, get_style
from .world import build_world

__all__ = ["generate", "choose_splits", "horizon_row"]

FRAME_STEP = 1.0        # metres per frame
SPEED = 3.0             # metres per second (timestamps)
DEPTH_SCALE = 256.0     # depth PNG: metres = value / 256


def choose_splits(eligible: np.ndarray, seed: int, train_fraction: float, test_fraction: float
                  ) -> list[str | None]:
    """Seeded, disjoint train / test frame subsets; ``(F,)`` list of ``'train' | 'test' | None``.

    The shares are of all ``F`` frames; frames are drawn in a seeded random order among the ``eligible``
    ones (``(F,)`` bool: frames whose simulated anchors carry at least two labels, as an annotator skips
    frames with nothing to contrast).

    Examples:
        >>> s = choose_splits(np.ones(20, bool), 0, 0.1, 0.1)
        >>> s.count("train"), s.count("test"), s.count(None)
        (2, 2, 16)
        >>> ok = np.zeros(20, bool); ok[:3] = True
        >>> s = choose_splits(ok, 0, 0.1, 0.1)
        >>> s.count("train") + s.count("test"), all(s[i] is None for i in range(3, 20))
        (3, True)
    """
    frames = len(eligible)
    rng = np.random.default_rng([seed, 3])
    perm = [int(i) for i in rng.permutation(frames) if eligible[i]]
    n_tr = max(int(round(train_fraction * frames)), 1 if train_fraction > 0 else 0)
    n_te = max(int(round(test_fraction * frames)), 1 if test_fraction > 0 else 0)
    out: list[str | None] = [None] * frames
    for i in perm[:n_tr]:
        out[i] = "train"
    for i in perm[n_tr:n_tr + n_te]:
        out[i] = "test"
    return out


def horizon_row(K: np.ndarray, world_from_camera: np.ndarray, width: int) -> float:
    """Lowest image row of the horizon (where world-horizontal rays land) over the image width."""
    r = world_from_camera[:3, :3]
    u = np.array([0.0, width - 1.0])
    a = r[2, 0] * (u - K[0, 2]) / K[0, 0] + r[2, 2]
    if abs(r[2, 1]) < 1e-9:
        return 0.0
    v = K[1, 2] - K[1, 1] * a / r[2, 1]
    return float(v.max())


def generate(subset: str, frames: int, seed: int, out_dir: str | Path, width: int = 640, height: int = 360,
             annotated_fraction: float = 0.1, test_fraction: float = 0.1, anchors_per_frame: int = 20,
             box_size: int | None = None, beams: int = 32, azimuths: int = 1024, lidar: bool = True,
             depth: bool = True, progress: bool = True) -> Path:
    """Generate subset ``subset`` (``'A' | 'B' | 'C'``) into ``out_dir``; returns the manifest path.

    Args:
        frames: number of frames (one per ``FRAME_STEP`` metres of drive).
        width, height: image size; ``box_size`` defaults to 32 px per 640 px of width.
        annotated_fraction, test_fraction: shares of frames given training / evaluation anchors (disjoint).
        beams, azimuths: LiDAR resolution; ``lidar=False`` skips the scans.
        depth: also write per-pixel z-depth PNGs (uint16, metres = value / 256, 0 = sky).

    Raises:
        OffroadError: bad arguments.
    """
    style = get_style(subset)
    if frames < 1 or width < 16 or height < 16:
        raise fail(f"need frames >= 1 and an image of at least 16x16, got frames={frames}, {width}x{height}")
    if not (0 <= annotated_fraction <= 1 and 0 <= test_fraction <= 1 and annotated_fraction + test_fraction <= 1):
        raise fail("annotated_fraction and test_fraction must lie in [0, 1] and sum to at most 1")
    for name, v in (("anchors_per_frame", anchors_per_frame), ("beams", beams), ("azimuths", azimuths)):
        if int(v) < 1:
            raise fail(f"{name} must be >= 1, got {v}", None, None, name)
    if box_size is not None and not 1 <= int(box_size) <= min(width, height):
        raise fail(f"box_size must lie in [1, {min(width, height)}], got {box_size}", None, None, "box_size")
    out = Path(out_dir)
    box = int(box_size) if box_size else max(8, int(round(32 * width / 640)))
    world = build_world(style, seed, length=frames * FRAME_STEP + 5.0)
    poses = rig.trajectory(world, frames, np.random.default_rng([seed, 5]), step=FRAME_STEP)
    K = rig.intrinsics(width, height)
    cam_v, lid_v = rig.camera_from_vehicle(), rig.lidar_from_vehicle()
    ray_z = pixel_rays(K, width, height)[:, 2].reshape(height, width)      # z-depth = range * ray_z
    recs: list[dict[str, Any]] = []
    anchors: list[tuple[np.ndarray, np.ndarray]] = []
    it: Any = range(frames)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"synth {subset}", unit="frame")
    for i in it:
        fid = f"{i:06d}"
        rng = np.random.default_rng([seed, 100, i])
        w_cam = world_from_sensor(poses[i], cam_v)
        img, mask, rng_m = render_frame(world, K, w_cam, width, height, rng, seed=seed)
        write_png(out / "images" / f"{fid}.png", img)
        write_png(out / "masks" / f"{fid}.png", mask)
        rec: dict[str, Any] = dict(id=fid, image=f"images/{fid}.png", mask=f"masks/{fid}.png",
                                   timestamp=round(i * FRAME_STEP / SPEED, 6), sequence=f"{subset}{seed}",
                                   pose=Pose(matrix=poses[i].tolist()))
        if depth:
            z = np.where(np.isfinite(rng_m), rng_m * ray_z, 0.0)
            write_png(out / "depth" / f"{fid}.png", np.clip(np.round(z * DEPTH_SCALE), 0, 65535).astype(np.uint16))
            rec["depth"] = Depth(path=f"depth/{fid}.png", scale=DEPTH_SCALE)
        if lidar:
            pts, lab = simulate_scan(world, world_from_sensor(poses[i], lid_v), rng, beams=beams, azimuths=azimuths)
            write_bytes(out / "lidar" / f"{fid}.bin", pts.astype("<f4").tobytes())
            write_bytes(out / "lidar" / f"{fid}.label", lab.astype("<u4").tobytes())
            rec.update(lidar=f"lidar/{fid}.bin", lidar_labels=f"lidar/{fid}.label")
        # the annotator's clicks on every frame (cheap); only the chosen frames keep them
        y0 = int(np.clip(np.ceil(horizon_row(K, w_cam, width)), 0, height))
        arng = np.random.default_rng([seed, 200, i])
        anchors.append(simulate_anchors(mask, n=anchors_per_frame, box_size=box, rng=arng, ignore_ids=(SKY_ID,),
                                        region=(0, y0, width, height)))
        recs.append(rec)
    eligible = np.array([len(np.unique(lab)) >= 2 for _, lab in anchors], bool)
    splits = choose_splits(eligible, seed, annotated_fraction, test_fraction)
    frames_out = []
    for rec, split, (boxes, labels) in zip(recs, splits, anchors):
        if split is not None:
            rec.update(split=split, anchors=[Anchor(box=tuple(float(v) for v in b), label=int(l))
                                             for b, l in zip(boxes, labels)])
        frames_out.append(Frame(**rec))
    write_png(out / "gt_map.png", world.classes)
    man = Manifest(
        dataset="synthetic", subset=subset,
        calibration=Calibration(image_size=(width, height), K=K.tolist(), distortion=[0.0] * 5,
                                camera_from_vehicle=cam_v.tolist(), lidar_from_vehicle=lid_v.tolist()),
        classes=[ClassInfo(id=c, name=n, color=col) for c, n, col in CLASSES],
        ignore_ids=[SKY_ID],
        ground_truth_map=GroundTruthMap(path="gt_map.png", origin=(float(world.origin[0]), float(world.origin[1])),
                                        resolution=float(world.res)),
        frames=frames_out,
    )
    path = save_manifest(man, out / "manifest.yaml")
    load_manifest(path)  # re-validate what was written (files exist, boxes inside the image)
    return path
