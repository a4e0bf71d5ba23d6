"""Tests of offroadlib.mapping.bev: grid, vote accumulation, flat and terrain-aware modes, outputs, scoring.

Hand-made worlds: a class map on the ground (stripes and patches) seen by a forward camera. The
segmentation is *rendered forward* (dense surface points projected with ``project_points``,
nearest point wins per pixel), so the maps are built by back-projection from images made the
other way round. Then tiny synthetic subsets (``offroadlib.data.synth``) with their ground-truth masks.
"""
import numpy as np
import pytest

from offroadlib.mapping import geometry as g
from offroadlib.data import transforms as tf
from offroadlib.io import read_mask
from offroadlib.mapping.scores import hungarian_mapping, score_map
from offroadlib.mapping.bev import BevGrid, SemanticMap, write_ply

W, H = 160, 90
RES = 0.1
GT_ORIGIN = (-10.0, -20.0)


def _gt_map():
    """True class map (400, 500) at 0.1 m: road |y| < 2, verge 2..4, grass beyond; patches of 3 along x."""
    r, c = np.mgrid[0:400, 0:500]
    x, y = GT_ORIGIN[0] + (c + 0.5) * RES, GT_ORIGIN[1] + (r + 0.5) * RES
    cls = np.where(np.abs(y) < 2, 0, np.where(np.abs(y) < 4, 1, 2))
    cls = np.where((cls == 2) & (np.floor(x / 4) % 3 == 0), 3, cls)
    return cls


def _terrain(x, y, bumpy):
    return 0.5 * np.sin(x / 2.5) * np.cos(y / 3.0) + 0.4 * np.sin(x / 1.7 + 1.0) if bumpy else 0.0 * x


def _cam():
    K = np.array([[90.0, 0, 79.5], [0, 90.0, 44.5], [0, 0, 1]])
    return g.CameraModel(K=K, width=W, height=H, lidar_from_vehicle=tf.make_transform(np.eye(3), [0, 0, -1.9]),
                         camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.6, 0.5, 8.0))


def _poses(bumpy):
    out = []
    for i, (x, yaw) in enumerate([(0.0, 0.0), (2.0, 0.08), (4.0, -0.05), (6.0, 0.0)]):
        z0 = float(_terrain(np.array([x]), np.array([0.0]), bumpy)[0])
        out.append(tf.make_transform(tf.quat_to_matrix([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]), [x, 0.0, z0]))
    return out


@pytest.fixture(scope="module")
def worlds():
    """gt map and, per world (flat / bumpy): surface points, classes, and per pose the rendered
    segmentation and a LiDAR scan (rendered once, shared by the tests)."""
    rng = np.random.default_rng(0)
    gt = _gt_map()
    n = 400_000
    xy = np.c_[rng.uniform(-2, 30, n), rng.uniform(-12, 12, n)]
    col = np.floor((xy[:, 0] - GT_ORIGIN[0]) / RES).astype(int)
    row = np.floor((xy[:, 1] - GT_ORIGIN[1]) / RES).astype(int)
    cls = gt[row, col]
    cam = _cam()
    out = {}
    for bumpy in (False, True):
        pts = np.c_[xy, _terrain(xy[:, 0], xy[:, 1], bumpy)]
        segs = [_render(cam, p, pts, cls) for p in _poses(bumpy)]
        scans = [_lidar(cam, p, pts, cls, rng) for p in _poses(bumpy)]
        out[bumpy] = (pts, cls, segs, scans)
    return gt, out


def _render(cam, pose, pts, cls):
    """Segmentation (H, W) int64 by forward projection, nearest surface point per pixel, -1 where none."""
    pc = tf.transform_points(cam.camera_from_vehicle @ tf.invert_transform(pose), pts)
    uv, _, inside = g.project_points(pc, cam)
    pix = np.rint(uv[inside, 1]).astype(int) * W + np.rint(uv[inside, 0]).astype(int)
    order = np.lexsort((pc[inside, 2], pix))
    first = np.unique(pix[order], return_index=True)[1]
    seg = np.full(H * W, -1, np.int64)
    seg[pix[order][first]] = cls[inside][order][first]
    return seg.reshape(H, W)


def _lidar(cam, pose, pts, cls, rng, n=40_000, max_range=20.0):
    """A LiDAR scan: the surface points nearest the sensor per 0.4 x 0.4 degree beam (occlusion), subsampled."""
    pl = tf.transform_points(cam.lidar_from_vehicle @ tf.invert_transform(pose), pts)
    rng_ = np.linalg.norm(pl, axis=1)
    near = np.flatnonzero(np.hypot(pl[:, 0], pl[:, 1]) < max_range)
    az = np.floor(np.degrees(np.arctan2(pl[near, 1], pl[near, 0])) / 0.4).astype(int)
    el = np.floor(np.degrees(np.arcsin(pl[near, 2] / rng_[near])) / 0.4).astype(int)
    beam = (az + 1000) * 1000 + el + 500
    order = np.lexsort((rng_[near], beam))
    visible = near[order][np.unique(beam[order], return_index=True)[1]]
    return pl[rng.choice(visible, min(n, visible.size), replace=False)]


def _build(worlds, bumpy, mode, perm=None, max_range=20.0):
    gt, w = worlds
    _, _, segs, scans = w[bumpy]
    cam = _cam()
    sm = SemanticMap(BevGrid.centered((15.0, 0.0), (40, 40), 0.2), 4, keep_points=True)
    for pose, seg, scan in zip(_poses(bumpy), segs, scans):
        if perm is not None:
            seg = np.where(seg >= 0, perm[np.maximum(seg, 0)], -1)
        if mode == "flat":
            c = sm.add_frame_flat(seg, cam, pose, max_range=max_range)
            assert c["pixels"] == c["no_ground"] + c["n_in"]
            assert c["n_in"] == c["unlabelled"] + c["outside_grid"] + c["accumulated"]
        else:
            tr = sm.add_frame_lidar(seg, scan, cam, pose)
            k = tr.counts
            assert k["n_in"] == k["invalid"] + k["behind"] + k["outside"] + k["unsegmented"] + k["labelled"]
            assert k["labelled"] == k["outside_grid"] + k["accumulated"]
            assert tr.points_world.shape == (k["labelled"], 3) and np.all(tr.labels_world >= 0)
            # world points sit where the scan's points are: back to LiDAR frame they match the input
            back = tf.transform_points(cam.lidar_from_vehicle @ tf.invert_transform(pose), tr.points_world)
            np.testing.assert_allclose(back, scan[tr.labelled], atol=1e-9)
    return sm, gt


META = {"origin": GT_ORIGIN, "resolution": RES}


# --- grid and accumulation ---------------------------------------------------------------------------
def test_grid_index_convention():
    grid = BevGrid((4.0, 2.0), 0.5, origin=(10.0, 20.0))
    assert grid.shape == (4, 8)
    flat, ok = grid.index(np.array([[10.0, 20.0], [10.74, 20.26], [13.99, 21.99], [14.0, 20.0], [9.99, 20.0],
                                    [np.nan, 20.0]]))
    assert ok.tolist() == [True, True, True, False, False, False]
    assert flat[:3].tolist() == [0, 0 * 8 + 1, 3 * 8 + 7]      # rows grow with y, columns with x
    np.testing.assert_allclose(grid.centers()[3, 7], [13.75, 21.75])
    assert BevGrid().shape == (200, 200)
    np.testing.assert_allclose(BevGrid().origin, [-20, -20])
    with pytest.raises(ValueError):
        BevGrid((4.0, 2.0), 0.0)


def test_add_points_votes_label_confidence_unknown():
    m = SemanticMap(BevGrid((2.0, 2.0), 1.0, origin=(0, 0)), n_labels=3)
    xy = np.array([[0.5, 0.5]] * 3 + [[1.5, 0.5]] * 2 + [[0.5, 1.5], [5, 5], [1.5, 1.5]])
    lab = np.array([2, 2, 1, 0, 1, -1, 0, 1])
    c = m.add_points(xy, lab)
    assert c == {"n_in": 8, "unlabelled": 1, "outside_grid": 1, "accumulated": 6}
    assert m.counts.sum() == 6 and m.counts.dtype == np.int64
    assert m.counts[0, 0].tolist() == [0, 1, 2]
    assert m.label_map().tolist() == [[2, 0], [-1, 1]]                  # tie [1, 1] -> lower id
    np.testing.assert_allclose(m.confidence(), [[2 / 3, 0.5], [0.0, 1.0]], rtol=1e-6)
    assert not np.isnan(m.confidence()).any()
    assert m.add_points(np.zeros((0, 2)), np.zeros(0, int))["n_in"] == 0
    with pytest.raises(ValueError, match="labels must be in"):
        m.add_points(xy[:1], np.array([3]))
    with pytest.raises(ValueError, match="expected shape"):
        m.add_points(xy, lab[:3])


def test_add_points_matches_slow_reference():
    rng = np.random.default_rng(3)
    grid = BevGrid((6.0, 4.0), 0.5, origin=(-1.0, 2.0))
    xy = rng.uniform(-2, 6, (3000, 2)) + [0, 3]
    lab = rng.integers(-1, 5, 3000)
    m = SemanticMap(grid, 5)
    m.add_points(xy, lab)
    ref = np.zeros_like(m.counts)
    for (x, y), l_ in zip(xy, lab):   # slow reference on purpose
        c, r = int(np.floor((x + 1.0) / 0.5)), int(np.floor((y - 2.0) / 0.5))
        if l_ >= 0 and 0 <= r < 8 and 0 <= c < 12:
            ref[r, c, l_] += 1
    np.testing.assert_array_equal(m.counts, ref)
    m32 = SemanticMap(grid, 5)                                            # float32 input, NaN rows outside
    xy32 = xy.astype(np.float32)
    xy32[:10] = np.nan
    c = m32.add_points(xy32, lab.astype(np.int32))
    assert c["n_in"] == c["unlabelled"] + c["outside_grid"] + c["accumulated"] == 3000
    assert m32.counts.sum() == c["accumulated"] and np.abs(m32.counts - ref).sum() <= 10 + 2
    with pytest.raises(ValueError, match="integers"):
        m32.add_points(xy[:2], np.array([0.0, 1.0]))


def test_score_map_majority_truth_ignore_and_mapping():
    gt = np.zeros((4, 4), np.int64)               # 0.1 m truth over [0, 0.4)^2
    gt[0, 0] = 2                                  # map cell (0, 0) covers truth [0:2, 0:2]: 3 x class 0, 1 x class 2
    gt[0:2, 2:4] = 7                              # map cell (0, 1): all class 7 (ignored)
    gt[2:4, 0:2] = [[1, 1], [1, 3]]               # map cell (1, 0): majority 1
    m = SemanticMap(BevGrid((0.4, 0.4), 0.2, origin=(0, 0)), 4)
    m.add_points(np.array([[0.1, 0.1], [0.3, 0.1], [0.1, 0.3], [0.1, 0.3], [0.1, 0.3], [0.3, 0.3]]),
                 np.array([0, 1, 1, 1, 2, 3]))
    meta = {"origin": (0.0, 0.0), "resolution": 0.1}
    r = score_map(m, gt, meta, ignore_ids=[7])
    # cells: (0,0) label 0 vs truth 0 right; (0,1) ignored; (1,0) label 1 (2 of 3) vs 1 right; (1,1) label 3 vs 0 wrong
    assert r["n_cells"] == 3 and r["accuracy"] == pytest.approx(2 / 3)
    assert r["conf_right"] == pytest.approx((1.0 + 2 / 3) / 2, rel=1e-6) and r["conf_wrong"] == pytest.approx(1.0)
    assert score_map(m, gt, meta, mapping={0: 0, 1: 1, 3: 0}, ignore_ids=[7])["accuracy"] == pytest.approx(1.0)
    assert score_map(m, gt, meta)["n_cells"] == 4                       # class 7 scored when not ignored
    far = score_map(m, gt, {"origin": (10.0, 10.0), "resolution": 0.1})
    assert far["n_cells"] == 0 and np.isnan(far["accuracy"])


# --- hand-made worlds ------------------------------------------------------------------------------
def test_flat_mode_on_flat_world_is_accurate(worlds):
    # within 12 m (measured 0.98); at 20 m pixel footprints of the 160x90 image reach metres (0.94)
    sm, gt = _build(worlds, False, "flat", max_range=12.0)
    r = score_map(sm, gt, META)
    assert r["n_cells"] > 3000 and r["accuracy"] > 0.97, r
    assert r["conf_right"] > r["conf_wrong"]
    far = score_map(_build(worlds, False, "flat", max_range=20.0)[0], gt, META)
    assert far["n_cells"] > r["n_cells"] and 0.9 < far["accuracy"] < r["accuracy"]


def test_lidar_mode_beats_flat_on_bumpy_world(worlds):
    flat, gt = _build(worlds, True, "flat")
    lid, _ = _build(worlds, True, "lidar")
    rf, rl = score_map(flat, gt, META), score_map(lid, gt, META)
    assert rl["accuracy"] > 0.93, rl
    assert rl["accuracy"] > rf["accuracy"] + 0.05, (rf, rl)


def test_hungarian_matching_recovers_permuted_ids(worlds):
    perm = np.array([2, 0, 3, 1])
    sm, gt = _build(worlds, False, "flat", perm=perm)
    base = score_map(_build(worlds, False, "flat")[0], gt, META)
    r = score_map(sm, gt, META, mapping="hungarian")
    assert r["mapping"] == {int(perm[k]): k for k in range(4)}
    assert r["accuracy"] == pytest.approx(base["accuracy"], abs=0.01)   # argmax ties follow the ids
    assert score_map(sm, gt, META)["accuracy"] < 0.5                     # identity mapping is wrong
    inv = np.argsort(perm)
    assert score_map(sm, gt, META, mapping=inv)["accuracy"] == pytest.approx(r["accuracy"])
    assert hungarian_mapping([0, 0, 1, 1, 1], [5, 5, 2, 2, 5]) == {0: 5, 1: 2}


def test_confidence_higher_where_right_with_noisy_segmentation(worlds):
    gt, w = worlds
    cam = _cam()
    rng = np.random.default_rng(5)
    sm = SemanticMap(BevGrid.centered((15.0, 0.0), (40, 40), 0.2), 4)
    for pose, seg in zip(_poses(False), w[False][2]):
        noisy = rng.random(seg.shape) < 0.3                               # 30 % of pixels get a random label
        seg = np.where(noisy & (seg >= 0), rng.integers(0, 4, seg.shape), seg)
        sm.add_frame_flat(seg, cam, pose, max_range=20.0)
    r = score_map(sm, gt, META)
    assert r["conf_wrong"] + 0.05 < r["conf_right"], r


def test_crop_ego_identity_and_rotation():
    m = SemanticMap(BevGrid((10.0, 10.0), 1.0), 3)
    rng = np.random.default_rng(2)
    centres = m.grid.centers().reshape(-1, 2)
    m.add_points(centres, rng.integers(0, 3, len(centres)))
    lab, conf, ego = m.crop_ego(np.eye(4), (4.0, 4.0))
    np.testing.assert_array_equal(lab, m.label_map()[3:7, 3:7])
    assert ego.shape == (4, 4) and np.all(conf == 1.0)
    yaw90 = tf.make_transform(tf.quat_to_matrix([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]), [0, 0, 0])
    lab90, _, _ = m.crop_ego(yaw90, (4.0, 4.0))
    # ego (row r, col c) = vehicle (x_c, y_r) = world (-y_r, x_c): world row = c, world col = 3 - r
    np.testing.assert_array_equal(lab90, m.label_map()[3:7, 3:7].T[::-1])
    far, fconf, _ = m.crop_ego(tf.make_transform(np.eye(3), [100, 0, 0]), (4.0, 4.0))
    assert np.all(far == -1) and np.all(fconf == 0)


def test_save_and_ply_round_trip(tmp_path, worlds):
    import open3d as o3d
    from skimage import io as skio

    sm, _ = _build(worlds, False, "lidar")
    pal = np.array([[128, 128, 128], [200, 150, 90], [60, 200, 60], [10, 90, 10]], np.uint8)
    paths = sm.save(tmp_path, pal)
    rgb = skio.imread(paths["labels_png"])
    assert rgb.shape == (200, 200, 3)
    lm = sm.label_map()
    np.testing.assert_array_equal(rgb[lm == 2][0], pal[2])
    assert np.all(rgb[lm < 0] == 0)
    conf = skio.imread(paths["confidence_png"])
    np.testing.assert_allclose(conf / 255.0, sm.confidence(), atol=0.5 / 255 + 1e-6)
    with np.load(paths["counts_npz"], allow_pickle=False) as z:
        np.testing.assert_array_equal(z["counts"], sm.counts)
        np.testing.assert_allclose(z["origin"], sm.grid.origin)
    ply = sm.to_ply(tmp_path / "pts.ply", pal)
    pcd = o3d.io.read_point_cloud(str(ply))
    assert len(pcd.points) == sm.counts.sum()
    cols = np.round(np.asarray(pcd.colors) * 255).astype(int)
    assert {tuple(c) for c in cols} <= {tuple(int(v) for v in p) for p in pal}
    assert not list(tmp_path.glob(".*tmp*"))                              # atomic writes leave no temp files
    with pytest.raises(ValueError, match="keep_points"):
        SemanticMap(sm.grid, 4).to_ply(tmp_path / "x.ply", pal)
    with pytest.raises(ValueError, match="expected shape"):
        write_ply(tmp_path / "y.ply", np.zeros((3, 2)), np.zeros(3, int), pal)


def test_confidence_in_camera(worlds):
    sm, _ = _build(worlds, False, "flat")
    cam = _cam()
    pose = _poses(False)[0]
    conf, known = sm.confidence_in_camera(cam, pose)
    assert conf.shape == (H, W) and conf.dtype == np.float32
    horizon = int(np.ceil(44.5 - 90 * np.tan(np.deg2rad(8.0))))          # rows above see no ground
    assert not known[: horizon - 1].any() and np.all(conf[: horizon - 1] == 0)
    assert known[-10:].mean() > 0.95
    assert np.all(conf[known] > 0) and np.all(conf[~known] == 0)
    # with a depth image of the same flat ground the two agree
    ground, ok = g.backproject_ground(g.pixel_grid(W, H), cam)
    z = tf.transform_points(cam.camera_from_vehicle, np.nan_to_num(ground))[:, 2]
    depth = np.where(ok, z, 0.0).reshape(H, W)
    conf_d, known_d = sm.confidence_in_camera(cam, pose, depth=depth)
    np.testing.assert_array_equal(known_d, known)
    np.testing.assert_allclose(conf_d[known], conf[known], atol=1e-6)


def test_flat_mode_world_plane_equals_vehicle_plane_for_level_pose(worlds):
    _, w = worlds
    cam = _cam()
    seg = w[False][2][2]
    pose = tf.make_transform(tf.quat_to_matrix([np.cos(0.1), 0, 0, np.sin(0.1)]), [4.0, 0.5, 2.0])
    a, b = SemanticMap(BevGrid.centered((15, 0), (40, 40)), 4), SemanticMap(BevGrid.centered((15, 0), (40, 40)), 4)
    a.add_frame_flat(seg, cam, pose, ground_z=0.0, max_range=20.0)
    b.add_frame_flat(seg, cam, pose, ground_z=2.0, max_range=20.0, plane="world")   # same plane, world z = 2
    np.testing.assert_array_equal(a.counts, b.counts)
    with pytest.raises(ValueError, match="plane"):
        a.add_frame_flat(seg, cam, pose, plane="sea")


def test_add_frame_depth_equals_flat_on_flat_ground(worlds):
    gt, w = worlds
    cam = _cam()
    pose = _poses(False)[1]
    seg = w[False][2][1]
    ground, ok = g.backproject_ground(g.pixel_grid(W, H), cam, max_range=20.0)
    z = tf.transform_points(cam.camera_from_vehicle, np.nan_to_num(ground))[:, 2]
    depth = np.where(ok, z, 0.0).reshape(H, W)
    a, b = SemanticMap(BevGrid.centered((15, 0), (40, 40)), 4), SemanticMap(BevGrid.centered((15, 0), (40, 40)), 4)
    a.add_frame_flat(seg, cam, pose, max_range=20.0)
    c = b.add_frame_depth(seg, depth, cam, pose)
    assert c["pixels"] == ok.sum()
    np.testing.assert_array_equal(a.counts, b.counts)


# --- synthetic subsets ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    from offroadlib.data.manifest import load_manifest
    from offroadlib.data.synth import generate  # a project module: a failing import fails the test, never skips it
    return {s: load_manifest(generate(s, 5, 0, tmp_path_factory.mktemp(f"syn{s}"), 160, 90, progress=False))
            for s in ("A", "C")}


def _synth_map(m, mode, perm=None, max_range=10.0):
    cam = g.camera_model(m.calibration)
    poses = [m.pose(f) for f in m.frames]
    centre = np.mean([p[:2, 3] for p in poses], axis=0) + [10.0, 0.0]
    n = max(c.id for c in m.classes if c.id not in m.ignore_ids) + 1
    sm = SemanticMap(BevGrid.centered(centre, (40, 40), 0.2), n)
    for f, pose in zip(m.frames, poses):
        seg = m.load_mask(f).astype(np.int64)
        seg[np.isin(seg, m.ignore_ids)] = -1
        if perm is not None:
            seg = np.where(seg >= 0, perm[np.maximum(seg, 0)], -1)
        if mode == "flat":
            sm.add_frame_flat(seg, cam, pose, max_range=max_range)
        else:
            p = m.load_lidar(f)
            sm.add_frame_lidar(seg, p[np.hypot(p[:, 0], p[:, 1]) < max_range], cam, pose)
    gt = read_mask(m.resolve(m.ground_truth_map.path))
    return score_map(sm, gt, m.ground_truth_map, mapping="hungarian" if perm is not None else None,
                     ignore_ids=m.ignore_ids)


@pytest.mark.parametrize("subset", ["A", "C"])
def test_synthetic_map_against_ground_truth(synth, subset):
    m = synth[subset]
    flat, lidar = _synth_map(m, "flat"), _synth_map(m, "lidar")
    # measured (5 frames, 160x90, 10 m): flat 0.86 / 0.60, LiDAR 0.95 / 0.83 on A / C; flat ground
    # is limited by the synthetic hills (ground 0.1-0.5 m above the vehicle plane 5-15 m ahead)
    assert flat["accuracy"] > 0.5 and flat["n_cells"] > 1000, flat
    assert lidar["accuracy"] > 0.75 and lidar["n_cells"] > 500, lidar
    assert lidar["accuracy"] >= flat["accuracy"], (flat, lidar)
    for r in (flat, lidar):
        assert r["conf_right"] > r["conf_wrong"], r
    perm = np.random.default_rng(0).permutation(8)
    lp = _synth_map(m, "lidar", perm=perm)
    assert lp["accuracy"] == pytest.approx(lidar["accuracy"], abs=0.02)
