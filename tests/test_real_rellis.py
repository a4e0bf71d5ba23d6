"""Real RELLIS-3D frame 000104 (../shared/data/rellis3d_example): LiDAR -> camera label transfer.

Raw files read here with small helpers (formats in the folder's PROVENANCE.md): ``transforms.yaml``
holds q (w, x, y, z) and t whose 4x4 must be *inverted* to map Ouster points into the camera;
``camera_info.txt`` is ``fx fy cx cy``; the plumb-bob distortion comes from the repository's
notebook (quoted in PROVENANCE). No vehicle frame is given. The camera looks along the Ouster
frame's -x (read off the inverted transform: optical axis = -x, right = +y, so the Ouster frame is
x backward, y right, z up), so our vehicle frame is the Ouster frame turned 180 degrees about z:
``lidar_from_vehicle = diag(-1, -1, 1)`` and ``camera_from_vehicle = camera_from_lidar @ lidar_from_vehicle``.
"""
import numpy as np
import pytest
import yaml
from conftest import shared_data
from skimage import io as skio

from offroadlib.mapping import geometry as g
from offroadlib.data import transforms as tf
from offroadlib.mapping import lidar as L
from offroadlib.mapping.bev import BevGrid, SemanticMap

DIST = [-0.134313, -0.025905, 0.002181, 0.00084, 0.0]
GRASS, TREE, BUSH = 3, 4, 19


@pytest.fixture(scope="module")
def rellis():
    root = shared_data("rellis3d_example")
    fx, fy, cx, cy = np.loadtxt(root / "camera_info.txt")
    k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    tr = yaml.safe_load((root / "transforms.yaml").read_text())["os1_cloud_node-pylon_camera_node"]
    stored = tf.pose_matrix([tr["t"][a] for a in "xyz"], [tr["q"][a] for a in "wxyz"])
    pts = np.fromfile(root / "000104.bin", dtype=np.float32).reshape(-1, 4)
    lab = (np.fromfile(root / "000104.label", dtype=np.uint32) & 0xFFFF).astype(np.int64)
    mask = skio.imread(root / "frame000104-1581624663_149.png").astype(np.int64)
    assert mask.shape == (1200, 1920) and pts.shape == (131072, 4) and lab.shape == (131072,)

    lidar_from_vehicle = np.diag([-1.0, -1.0, 1.0, 1.0])

    def cam(camera_from_lidar, dist=DIST):
        return g.CameraModel(K=k, width=1920, height=1200, camera_from_vehicle=camera_from_lidar @ lidar_from_vehicle,
                             distortion=dist, lidar_from_vehicle=lidar_from_vehicle)
    return {"pts": pts, "lab": lab, "mask": mask, "stored": stored, "cam": cam}


def _agreement(r, lab):
    m = r.labelled
    return float(np.mean(r.labels[m] == lab[m])), int(m.sum())


def test_rellis_inverted_transform_transfers_labels(rellis):
    cam = rellis["cam"](tf.invert_transform(rellis["stored"]))
    r = L.transfer_labels(rellis["pts"], rellis["mask"], cam)
    c = r.counts
    assert c["n_in"] == 131072 and c["invalid"] == 53364                   # no-return (0, 0, 0) points
    assert c["n_in"] == c["invalid"] + c["behind"] + c["outside"] + c["unsegmented"] + c["labelled"]
    agree, n = _agreement(r, rellis["lab"])
    # measured: 7,615 in-image points, 76.9 % agreement (PROVENANCE: 7,616 and 76.7 %)
    assert 7000 < n < 8500 and agree >= 0.70, (n, agree)
    per = {cl: np.mean(r.labels[r.labelled & (rellis["lab"] == cl)] == cl) for cl in (TREE, BUSH, GRASS)}
    assert per[TREE] > 0.85 and per[BUSH] > 0.8 and per[GRASS] > 0.45, per
    # without distortion nearly the same near the image centre (PROVENANCE: 77.3 %)
    r0 = L.transfer_labels(rellis["pts"], rellis["mask"], rellis["cam"](tf.invert_transform(rellis["stored"]), None))
    assert abs(_agreement(r0, rellis["lab"])[0] - agree) < 0.02


def test_rellis_stored_transform_without_inversion_fails(rellis):
    r = L.transfer_labels(rellis["pts"], rellis["mask"], rellis["cam"](rellis["stored"]))
    agree, n = _agreement(r, rellis["lab"])
    assert n > 1000 and agree < 0.05, (n, agree)


def test_rellis_height_statistics_tree_bush_above_grass(rellis):
    pts, lab = rellis["pts"], rellis["lab"]
    ok = lab > 0                                                            # 0 = void / no return
    s = L.height_stats(pts[ok, :3], lab[ok], ids=[GRASS, TREE, BUSH])
    med = {i: float(np.median(s[i]["cell_mean"])) for i in s}
    var = {i: float(np.median(s[i]["cell_var"])) for i in s}
    # measured: cell mean height grass 0.03, bush 0.45, tree 1.45 m; variance grass 2.9e-4, bush 2.5e-2, tree 0.29
    assert med[TREE] > med[GRASS] + 0.5 and med[BUSH] > med[GRASS] + 0.3, med
    assert var[TREE] > var[GRASS] and var[BUSH] > var[GRASS], var
    assert all(s[i]["n_cells"] >= 20 for i in s)
    # heights above the vehicle (LiDAR) frame: same order, offset by the sensor height
    sv = L.height_stats(pts[ok, :3], lab[ok], ids=[GRASS, TREE], reference="vehicle")
    assert np.median(sv[TREE]["height"]) > np.median(sv[GRASS]["height"])


def test_rellis_one_frame_bev_map(rellis, tmp_path):
    cam = rellis["cam"](tf.invert_transform(rellis["stored"]))
    r = cam.vehicle_from_camera[:3, :3]
    assert r[:, 2] @ [1, 0, 0] > 0.99 and r[:, 0] @ [0, -1, 0] > 0.99   # camera looks along vehicle +x
    sm = SemanticMap(BevGrid((40.0, 40.0), 0.2, origin=(0.0, -20.0)), 35, keep_points=True)
    seg = np.where(rellis["mask"] == 7, -1, rellis["mask"])                # sky is never mapped
    tr = sm.add_frame_lidar(seg, rellis["pts"], cam, np.eye(4))
    assert tr.counts["labelled"] == tr.counts["accumulated"] + tr.counts["outside_grid"]
    assert tr.counts["accumulated"] > 0.95 * tr.counts["labelled"]       # in-image points lie ahead, within 40 m
    lm = sm.label_map()
    voted = lm >= 0
    assert voted.sum() > 300 and set(np.unique(lm[voted])) <= {3, 4, 8, 9, 17, 18, 19, 31, 33}
    pal = np.zeros((35, 3), np.uint8)
    pal[[3, 4, 19, 31, 33]] = [(0, 102, 0), (0, 255, 0), (255, 153, 204), (134, 255, 239), (99, 66, 34)]
    paths = sm.save(tmp_path, pal)
    assert paths["labels_png"].stat().st_size > 0
    assert sm.to_ply(tmp_path / "rellis.ply", pal).stat().st_size > 0
