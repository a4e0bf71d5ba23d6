"""Tests of offroadlib.mapping.geometry: transforms, quaternions, projection, back-projection."""
import numpy as np
import pytest

from offroadlib.mapping import geometry as g
from offroadlib.data import transforms as tf
from offroadlib.data.records import Calibration, Pose

RNG = np.random.default_rng(0)


def _cam(dist=None, pitch=8.0, w=160, h=90):
    K = np.array([[90.0, 0, 79.5], [0, 92.0, 44.5], [0, 0, 1]])
    return g.CameraModel(K=K, width=w, height=h, distortion=dist,
                         camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.6, 0.5, pitch))


def _rand_quats(n):
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quaternion_known_value_and_manifest_agreement():
    r = tf.quat_to_matrix([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])   # +90 deg about z: x -> y
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    for q in _rand_quats(20):
        m = Pose(position=(1, 2, 3), quaternion=tuple(q)).as_matrix()
        np.testing.assert_allclose(tf.quat_to_matrix(q), m[:3, :3], atol=1e-12)
        np.testing.assert_allclose(tf.pose_matrix([1, 2, 3], q), m, atol=1e-12)


def test_quaternion_round_trip_both_ways():
    q = _rand_quats(50)
    r = tf.quat_to_matrix(q)
    assert r.shape == (50, 3, 3)
    q2 = tf.matrix_to_quat(r)
    assert np.all(q2[:, 0] >= 0)
    np.testing.assert_allclose(q2, q * np.sign(q[:, :1]), atol=1e-10)
    np.testing.assert_allclose(tf.matrix_to_quat(tf.make_transform(r[0], [1, 2, 3])), q2[0], atol=1e-12)


def test_quaternion_errors():
    with pytest.raises(ValueError, match="zero norm"):
        tf.quat_to_matrix([0, 0, 0, 0])
    with pytest.raises(ValueError, match="expected shape"):
        tf.quat_to_matrix([1, 0, 0])


def test_invert_and_transform_points():
    t = tf.pose_matrix([1.0, -2.0, 0.5], _rand_quats(1)[0])
    np.testing.assert_allclose(t @ tf.invert_transform(t), np.eye(4), atol=1e-12)
    p = RNG.normal(size=(7, 4))
    homog = (t @ np.c_[p[:, :3], np.ones(7)].T).T[:, :3]
    np.testing.assert_allclose(tf.transform_points(t, p), homog, atol=1e-12)   # extra column ignored
    assert tf.transform_points(t, np.zeros((0, 3))).shape == (0, 3)
    bad = np.eye(4)
    bad[0, 0] = 2
    with pytest.raises(ValueError, match="not rigid"):
        tf.invert_transform(bad)
    with pytest.raises(ValueError, match=r"\(N, 3\+\)"):
        tf.transform_points(t, np.zeros((5, 2)))


def test_camera_axes_convention():
    cam = _cam(pitch=0.0)
    # a point 10 m ahead and 1 m to the left of the vehicle, at camera height: left of centre, on the horizon row
    pc = tf.transform_points(cam.camera_from_vehicle, [[10.5, 1.0, 1.6]])
    np.testing.assert_allclose(pc, [[-1.0, 0.0, 10.0]], atol=1e-12)
    uv, front, inside = g.project_points(pc, cam)
    assert front[0] and inside[0]
    np.testing.assert_allclose(uv, [[79.5 - 9.0, 44.5]], atol=1e-9)


def test_distortion_known_value_and_inverse():
    d = np.array([0.1, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(g.distort_normalized(np.array([[0.1, 0.2]]), d), [[0.1005, 0.201]], atol=1e-12)
    d = np.array([-0.134313, -0.025905, 0.002181, 0.00084, 0.0])   # RELLIS camera
    xy = RNG.uniform(-0.4, 0.4, (200, 2))
    np.testing.assert_allclose(g.undistort_normalized(g.distort_normalized(xy, d), d), xy, atol=1e-9)
    assert g.distort_normalized(xy, None) is xy


@pytest.mark.parametrize("dist", [None, [-0.2, 0.05, 0.001, -0.002, 0.0]])
def test_project_backproject_ground_round_trip(dist):
    cam = _cam(dist)
    xy = np.c_[RNG.uniform(3, 30, 500), RNG.uniform(-8, 8, 500)]
    pts = np.c_[xy, np.zeros(500)]
    uv, front, inside = g.project_points(tf.transform_points(cam.camera_from_vehicle, pts), cam)
    assert front.all() and inside.sum() > 100
    back, ok = g.backproject_ground(uv[inside], cam)
    assert ok.all()
    np.testing.assert_allclose(back, pts[inside], atol=1e-6)


def test_projection_drops_behind_and_outside_explicitly():
    cam = _cam()
    pc = np.array([[0, 0, 5.0], [0, 0, -5.0], [0, 0, 0.0], [100, 0, 5.0], [0, 0, 1e-4]])
    uv, front, inside = g.project_points(pc, cam)
    assert front.tolist() == [True, False, False, True, False]
    assert inside.tolist() == [True, False, False, False, False]
    assert np.isnan(uv[1]).all() and np.isfinite(uv[3]).all()
    uv, front, inside = g.project_points(np.zeros((0, 3)), cam)
    assert uv.shape == (0, 2) and front.shape == (0,)


def test_pixel_edges_use_centre_convention():
    cam = _cam(pitch=0.0)
    # u = -0.49 and u = W - 0.51 are inside; u = -0.51 is not
    u = np.array([-0.49, cam.width - 0.51, -0.51])
    pc = np.c_[(u - cam.K[0, 2]) / cam.K[0, 0], np.zeros(3), np.ones(3)]
    assert g.project_points(pc, cam)[2].tolist() == [True, True, False]


def test_distortion_fold_back_is_outside():
    cam = _cam([-0.1, 0.0, 0.0, 0.0, 0.0])
    # 71 degrees off axis: x (1 - 0.1 x^2) folds it back into the image; it must count as outside
    pc = np.array([[2.87, 0.0, 1.0]])
    uv, front, inside = g.project_points(pc, cam)
    assert 0 <= uv[0, 0] < cam.width and not inside[0]


def test_backproject_ground_horizon_and_range():
    cam = _cam(pitch=0.0)
    uv = np.array([[79.5, 10.0], [79.5, 44.5], [79.5, 80.0], [79.5, 46.0]])   # above, on, below horizon, far
    xyz, ok = g.backproject_ground(uv, cam, max_range=50.0)
    assert ok.tolist() == [False, False, True, False]
    np.testing.assert_allclose(xyz[2], [0.5 + 1.6 * 92.0 / 35.5, 0.0, 0.0], atol=1e-9)
    assert np.isnan(xyz[0]).all()
    xyz, ok = g.backproject_ground(uv[2:3], cam, ground_z=-0.4)
    np.testing.assert_allclose(xyz[0], [0.5 + 2.0 * 92.0 / 35.5, 0.0, -0.4], atol=1e-9)


@pytest.mark.parametrize("kind", ["z", "range"])
def test_backproject_depth_recovers_flat_ground(kind):
    cam = _cam([-0.1, 0.01, 0.0, 0.0, 0.0])
    uv = g.pixel_grid(cam.width, cam.height)
    ground, ok = g.backproject_ground(uv, cam)
    pc = tf.transform_points(cam.camera_from_vehicle, ground[ok])
    depth = np.zeros((cam.height, cam.width))
    val = pc[:, 2] if kind == "z" else np.linalg.norm(pc, axis=1)
    depth[uv[ok, 1].astype(int), uv[ok, 0].astype(int)] = val
    pts, pix = g.backproject_depth(depth, cam, kind=kind)
    assert len(pts) == ok.sum()
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(pts, ground[ok], atol=1e-6)
    assert pix.dtype == np.int64
    pts2, pix2 = g.backproject_depth(depth, cam, kind=kind, stride=2, row_start=60)
    assert np.all(pix2[:, 1] >= 60) and np.all(pix2 % 2 == 0)
    with pytest.raises(ValueError, match="expected shape"):
        g.backproject_depth(depth[:10], cam)
    with pytest.raises(ValueError, match="kind"):
        g.backproject_depth(depth, cam, kind="disparity")


def test_camera_model_from_manifest_calibration():
    lfv = tf.make_transform(np.eye(3), [-0.2, 0.0, -1.9])
    calib = Calibration(image_size=(160, 90), K=[[90, 0, 79.5], [0, 92, 44.5], [0, 0, 1]],
                        distortion=[0.0, 0.0, 0.0, 0.0],
                        camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.6).tolist(),
                        lidar_from_vehicle=lfv.tolist())
    cam = g.camera_model(calib)
    assert (cam.width, cam.height) == (160, 90) and cam.distortion is None   # all-zero distortion dropped
    p_lidar = np.array([[5.0, 1.0, -1.0]])
    direct = tf.transform_points(cam.camera_from_vehicle, tf.transform_points(tf.invert_transform(lfv), p_lidar))
    np.testing.assert_allclose(tf.transform_points(cam.camera_from_lidar, p_lidar), direct, atol=1e-12)
    assert g.camera_model(cam) is cam
    with pytest.raises(ValueError, match="distortion"):
        g.CameraModel(K=cam.K, width=10, height=10, camera_from_vehicle=np.eye(4), distortion=[1, 2])


def test_register_point_clouds_recovers_known_motion():
    rng = np.random.default_rng(4)
    # a structured scene: ground, two side walls and a box (planes in three directions)
    ground = np.c_[rng.uniform(0, 20, 6000), rng.uniform(-6, 6, 6000), np.zeros(6000)]
    walls = np.c_[rng.uniform(0, 20, 4000), np.repeat([-6.0, 6.0], 2000), rng.uniform(0, 3, 4000)]
    box = np.c_[np.full(1500, 10.0), rng.uniform(-1, 1, 1500), rng.uniform(0, 2, 1500)]
    box2 = np.c_[rng.uniform(10, 12, 1500), np.full(1500, 1.0), rng.uniform(0, 2, 1500)]
    target = np.concatenate([ground, walls, box, box2])
    yaw = np.deg2rad(2.0)
    true = tf.make_transform(tf.quat_to_matrix([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]), [0.3, -0.1, 0.02])
    source = tf.transform_points(tf.invert_transform(true), target)      # target = true @ source
    est, fit = g.register_point_clouds(source, target, voxel=0.1, max_distance=0.5)
    assert fit > 0.9
    np.testing.assert_allclose(est[:3, 3], true[:3, 3], atol=0.02)
    np.testing.assert_allclose(est[:3, :3], true[:3, :3], atol=2e-3)


def test_sensor_poses_chain():
    cam = _cam()
    cam.lidar_from_vehicle = tf.make_transform(np.eye(3), [0.0, 0.0, -1.9])
    wfv = tf.pose_matrix([10.0, 5.0, 0.3], [np.cos(0.3), 0, 0, np.sin(0.3)])
    p = g.sensor_poses(cam, wfv)
    # the camera centre sits 0.5 m ahead, 1.6 m up in the vehicle frame; the LiDAR 1.9 m up
    np.testing.assert_allclose(p["world_from_camera"][:3, 3], tf.transform_points(wfv, [[0.5, 0, 1.6]])[0], atol=1e-12)
    np.testing.assert_allclose(p["world_from_lidar"][:3, 3], tf.transform_points(wfv, [[0, 0, 1.9]])[0], atol=1e-12)
    pw = np.array([[20.0, 3.0, 0.0]])
    via_cam = tf.transform_points(p["world_from_camera"], tf.transform_points(tf.invert_transform(p["world_from_camera"]), pw))
    np.testing.assert_allclose(via_cam, pw, atol=1e-12)
    assert "world_from_lidar" not in g.sensor_poses(_cam(), wfv)


RATIONAL = [0.35, -0.12, 0.0012, -0.0008, 0.02, 0.61, -0.05, 0.03]   # a wide-angle lens: k4-k6 matter


@pytest.mark.parametrize("dist", [[-0.134313, -0.025905, 0.002181, 0.00084, 0.0], RATIONAL])
def test_projection_matches_kornias_opencv_model(dist):
    """project_points against kornia's distort_points (OpenCV's Brown-Conrady model, 5 or 8 coefficients)."""
    import torch
    from kornia.geometry.calibration import distort_points

    cam = _cam(dist)
    pc = np.c_[RNG.uniform(-0.6, 0.6, (300, 2)), np.ones(300)] * RNG.uniform(2, 20, (300, 1))
    uv, front, _ = g.project_points(pc, cam)
    ideal = pc[:, :2] / pc[:, 2:] @ cam.K[:2, :2].T + cam.K[:2, 2]
    ref = distort_points(torch.from_numpy(ideal)[None], torch.from_numpy(cam.K)[None],
                         torch.tensor(dist, dtype=torch.float64)[None])[0].numpy()
    assert front.all()
    np.testing.assert_allclose(uv, ref, atol=1e-8)


def test_rational_distortion_inverts_and_reduces_to_plumb_bob():
    d = np.array(RATIONAL)
    xy = RNG.uniform(-0.5, 0.5, (200, 2))
    np.testing.assert_allclose(g.undistort_normalized(g.distort_normalized(xy, d), d), xy, atol=1e-9)
    five = [-0.2, 0.05, 0.001, -0.002, 0.01]
    cam8, cam5 = _cam(five + [0.0, 0.0, 0.0]), _cam(five)
    assert cam8.distortion.shape == (5,)   # k4 = k5 = k6 = 0: the plumb-bob model, bit for bit
    pc = np.c_[RNG.uniform(-0.5, 0.5, (50, 2)), np.ones(50)]
    assert np.array_equal(g.project_points(pc, cam8)[0], g.project_points(pc, cam5)[0])
    assert _cam(RATIONAL).distortion.shape == (8,)
    with pytest.raises(ValueError, match="rational"):
        _cam([0.1] * 6)


def test_manifest_and_camera_info_carry_the_rational_model():
    from types import SimpleNamespace as NS

    from offroadlib.data.adapters import ros_msgs as rm
    from offroadlib.data.records import Calibration

    assert Calibration(image_size=(10, 10), distortion=RATIONAL).distortion == RATIONAL
    with pytest.raises(ValueError, match="rational polynomial"):
        Calibration(image_size=(10, 10), distortion=[0.1] * 6)
    k = [100.0, 0, 50, 0, 100, 40, 0, 0, 1]
    info = rm.camera_info(NS(width=100, height=80, k=k, d=RATIONAL, distortion_model="rational_polynomial"))
    assert info["distortion"] == RATIONAL
    info = rm.camera_info(NS(width=100, height=80, k=k, d=RATIONAL[:5] + [0, 0, 0],
                             distortion_model="rational_polynomial"))
    assert info["distortion"] == RATIONAL[:5]
    with pytest.raises(ValueError, match="leave out --camera-info-topic"):
        rm.camera_info(NS(width=100, height=80, k=k, d=[0.1, 0.01, 0.0, 0.0], distortion_model="double_sphere"))
    for name in ("equidistant", "fisheye"):
        info = rm.camera_info(NS(width=100, height=80, k=k, d=FISHEYE, distortion_model=name))
        assert info["distortion"] == FISHEYE and info["distortion_model"] == "equidistant"


FISHEYE = [0.08, -0.02, 0.004, -0.0005]   # an equidistant (cv::fisheye) lens


def _fish(dist=FISHEYE, w=640, h=480):
    K = np.array([[230.0, 0, 319.5], [0, 230.0, 239.5], [0, 0, 1]])
    return g.CameraModel(K=K, width=w, height=h, distortion=dist, distortion_model="equidistant",
                         camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.2, pitch_deg=10.0))


def test_fisheye_projection_matches_kornias_kannala_brandt():
    import torch
    from kornia.geometry.camera.distortion_kannala_brandt import (distort_points_kannala_brandt,
                                                                  undistort_points_kannala_brandt)

    cam = _fish()
    params = torch.tensor([230.0, 230.0, 319.5, 239.5, *FISHEYE], dtype=torch.float64)
    pc = np.c_[RNG.uniform(-1.6, 1.6, (400, 2)), np.ones(400)] * RNG.uniform(1, 30, (400, 1))   # up to ~66 degrees
    uv, front, _ = g.project_points(pc, cam)
    ref = distort_points_kannala_brandt(torch.from_numpy(pc[:, :2] / pc[:, 2:]), params).numpy()
    assert front.all()
    np.testing.assert_allclose(uv, ref, atol=1e-8)
    rays = g.pixel_rays(uv, cam)
    back = undistort_points_kannala_brandt(torch.from_numpy(uv), params).numpy()
    np.testing.assert_allclose(rays[:, :2], back, atol=1e-6)
    np.testing.assert_allclose(rays[:, :2], pc[:, :2] / pc[:, 2:], atol=1e-8)


def test_fisheye_ground_round_trip_and_zero_coefficients_kept():
    cam = _fish()
    xy = np.c_[RNG.uniform(2, 25, 500), RNG.uniform(-10, 10, 500)]
    pts = np.c_[xy, np.zeros(500)]
    uv, front, inside = g.project_points(tf.transform_points(cam.camera_from_vehicle, pts), cam)
    assert inside.sum() > 200
    back, ok = g.backproject_ground(uv[inside], cam)
    assert ok.all()
    np.testing.assert_allclose(back, pts[inside], atol=1e-6)
    ideal = _fish([0.0] * 4)   # the ideal equidistant lens: radius = angle, not a pinhole
    assert ideal.distortion is not None and ideal.distortion_model == "equidistant"
    p = np.array([[1.0, 0.0, 1.0]])   # 45 degrees off axis: pi / 4 against tan(pi / 4) = 1
    assert g.project_points(p, ideal)[0][0, 0] == pytest.approx(319.5 + 230.0 * np.pi / 4)
    with pytest.raises(ValueError, match="equidistant"):
        _fish([0.1] * 5)


def test_manifest_calibration_carries_the_fisheye_model(tmp_path):
    from offroadlib.data.records import Calibration

    c = Calibration(image_size=(640, 480), K=[[230.0, 0, 319.5], [0, 230.0, 239.5], [0, 0, 1]],
                    distortion=FISHEYE, distortion_model="equidistant",
                    camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.2).tolist())
    assert c.distortion == FISHEYE   # 4 values, not padded as plumb-bob's 4 are
    assert Calibration(image_size=(9, 9), distortion=FISHEYE).distortion == FISHEYE + [0.0]
    cam = g.camera_model(c)
    assert cam.distortion_model == "equidistant" and cam.distortion.tolist() == FISHEYE
    from PIL import Image

    from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
    from offroadlib.data.records import Frame

    Image.new("RGB", (640, 480)).save(tmp_path / "a.png")
    path = save_manifest(Manifest(dataset="fish", calibration=c, frames=[Frame(id="a", image="a.png")]),
                         tmp_path / "m.yaml")
    assert "distortion_model: equidistant" in path.read_text()
    back = load_manifest(path).calibration
    assert back.distortion == FISHEYE and back.distortion_model == "equidistant"
    for bad in ({"distortion_model": "equidistant"}, {"distortion": FISHEYE + [0.0], "distortion_model": "equidistant"},
                {"distortion": FISHEYE, "distortion_model": "rational_polynomial"}, {"distortion_model": "kb8"}):
        with pytest.raises(ValueError):
            Calibration(image_size=(9, 9), **bad)
