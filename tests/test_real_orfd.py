"""Real ORFD frames (../shared/data/orfd_examples): depth back-projection and a 6-frame BEV map.

The raw files are read here with small helpers (the dataset adapter is another module). Frames:
``cam_RT`` maps the levelled LiDAR frame L (x right, y forward, z up, read off cam_RT) to the camera;
our vehicle frame is L turned to x forward, y left (origin at the LiDAR, so the ground is near
z = -1.70 m). ORFD has no poses: the frames are placed by chaining point-to-plane ICP between
consecutive depth clouds (frame 0 = world). ORFD has no labels either: the segmentation is a
stand-in, K-means on pixel colours (k = 4), enough to exercise the mapping, not to judge it.
"""
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data
from skimage import io as skio

from offroadlib.mapping import geometry as g
from offroadlib.mapping.bev import BevGrid, SemanticMap

L_FROM_VEHICLE = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _read_calib(path: Path) -> dict:
    out = {}
    for line in path.read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            out[k.strip()] = np.array(v.split(), dtype=np.float64)
    return out


@pytest.fixture(scope="module")
def orfd():
    root = shared_data("orfd_examples") / "y0613_1242"
    stamps = sorted(p.stem for p in (root / "calib").glob("*.txt"))
    c = _read_calib(root / "calib" / f"{stamps[0]}.txt")
    cam = g.CameraModel(K=c["cam_K"].reshape(3, 3), width=1280, height=720,
                        camera_from_vehicle=c["cam_RT"].reshape(4, 4) @ L_FROM_VEHICLE)
    depth = [skio.imread(root / "dense_depth" / f"{t}.png").astype(np.float64) / 256.0 for t in stamps]
    return root, stamps, cam, depth


def test_orfd_calibration_axes(orfd):
    _, _, cam, _ = orfd
    r = cam.vehicle_from_camera[:3, :3]
    # camera z (optical axis) looks along vehicle +x, camera y (down) along vehicle -z, within ~8 degrees
    assert r[:, 2] @ [1, 0, 0] > 0.99 and r[:, 1] @ [0, 0, -1] > 0.99


def test_orfd_depth_lands_on_ground_plane(orfd):
    _, stamps, cam, depth = orfd
    for i, d in enumerate(depth):
        assert d.shape == (720, 1280) and 0.7 < np.mean(d > 0) < 0.95
        pts, _ = g.backproject_depth(d, cam, row_start=380, stride=2)        # lower image
        z = pts[:, 2]
        a = np.c_[pts[:, :2], np.ones(len(z))]
        coef = np.linalg.lstsq(a, z, rcond=None)[0]
        resid = z - a @ coef
        # measured: mean z -1.70..-1.72 m, plane-fit residual std 0.038-0.040 m, 5-15 m ahead
        assert -1.75 < z.mean() < -1.66 and resid.std() < 0.05 and z.std() < 0.08
        assert 4.0 < np.percentile(pts[:, 0], 1) and np.percentile(pts[:, 0], 99) < 20.0
        if i:
            continue
        # the depth is along the optical axis: read as Euclidean range the ground bends away from a plane
        pr, _ = g.backproject_depth(d, cam, kind="range", row_start=380, stride=2)
        ar = np.c_[pr[:, :2], np.ones(len(pr))]
        rr = pr[:, 2] - ar @ np.linalg.lstsq(ar, pr[:, 2], rcond=None)[0]
        assert rr.std() > resid.std()


def _segment_colours(images, k=4, seed=0):
    """Stand-in segmentation: K-means on RGB of the lower 60 % of the first frame, applied to all."""
    from sklearn.cluster import KMeans

    rng = np.random.default_rng(seed)
    lo = int(0.4 * images[0].shape[0])
    sample = images[0][lo:].reshape(-1, 3)[rng.choice((images[0].shape[0] - lo) * images[0].shape[1], 20000)]
    km = KMeans(k, n_init=3, random_state=seed).fit(sample.astype(np.float32))
    segs = []
    for im in images:
        lab = km.predict(im.reshape(-1, 3).astype(np.float32)).reshape(im.shape[:2]).astype(np.int64)
        lab[:lo] = -1
        segs.append(lab)
    return segs


def test_orfd_bev_map_of_six_frames(orfd, tmp_path):
    root, stamps, cam, depth = orfd
    images = [skio.imread(root / "image_data" / f"{t}.png")[..., :3] for t in stamps]
    segs = _segment_colours(images)
    # odometry by ICP between consecutive depth clouds (vehicle frame); world = vehicle frame of frame 0
    clouds = [g.backproject_depth(d, cam, stride=4, max_depth=30.0)[0] for d in depth]
    poses, fits = [np.eye(4)], []
    for i in range(1, len(clouds)):
        t, fit = g.register_point_clouds(clouds[i], clouds[i - 1], voxel=0.25, max_distance=0.5)
        poses.append(poses[-1] @ t)
        fits.append(fit)
    fwd = [p[0, 3] for p in poses]
    assert min(fits) > 0.9
    assert np.all(np.diff(fwd) > -0.02) and 0.05 < fwd[-1] < 3.0             # slow forward drive, 0.7 s in all
    assert all(abs(p[1, 3]) < 0.5 and abs(p[2, 3]) < 0.2 for p in poses)
    grid = BevGrid((40.0, 40.0), 0.2, origin=(0.0, -20.0))                       # 40 m ahead, 20 m each side
    terr = SemanticMap(grid, 4, keep_points=True)
    flat = SemanticMap(grid, 4)
    per_frame = []
    for seg, d, pose in zip(segs, depth, poses):
        c = terr.add_frame_depth(seg, d, cam, pose, stride=2, max_depth=40.0)
        assert c["n_in"] == c["unlabelled"] + c["outside_grid"] + c["accumulated"]
        flat.add_frame_flat(seg, cam, pose, stride=2, ground_z=-1.71, max_range=40.0)
        one = SemanticMap(grid, 4)
        one.add_frame_depth(seg, d, cam, pose, stride=2, max_depth=40.0)
        per_frame.append(one.label_map())
    lm, lf = terr.label_map(), flat.label_map()
    assert (lm >= 0).sum() > 5000 and (lf >= 0).sum() > 5000
    # flat ground at the measured plane height and the depth-based map agree on most cells (measured 0.75)
    both = (lm >= 0) & (lf >= 0)
    assert np.mean(lm[both] == lf[both]) > 0.65
    # consecutive frames agree where both voted (consistency of placement and segmentation)
    agree = [np.mean(a[(a >= 0) & (b >= 0)] == b[(a >= 0) & (b >= 0)]) for a, b in zip(per_frame, per_frame[1:])]
    assert min(agree) > 0.7, agree
    paths = terr.save(tmp_path, np.array([[200, 60, 60], [60, 200, 60], [60, 60, 200], [200, 200, 60]], np.uint8))
    assert all(Path(p).stat().st_size > 0 for p in paths.values())
    terr.to_ply(tmp_path / "orfd.ply", np.array([[200, 60, 60], [60, 200, 60], [60, 60, 200], [200, 200, 60]]))
    conf, known = terr.confidence_in_camera(cam, poses[-1], depth=depth[-1])
    assert known[400:].mean() > 0.5 and conf[known].min() > 0
