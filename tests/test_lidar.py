"""Tests of offroadlib.mapping.lidar: label transfer with counts, local ground, per-label height statistics."""
import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest

from offroadlib.mapping import geometry as g
from offroadlib.data import transforms as tf
from offroadlib.mapping import lidar as L
from offroadlib import plots

RNG = np.random.default_rng(1)
W, H = 160, 90


def _cam():
    K = np.array([[90.0, 0, 79.5], [0, 90.0, 44.5], [0, 0, 1]])
    lfv = tf.make_transform(np.eye(3), [0.0, 0.0, -1.9])          # LiDAR 1.9 m above the vehicle origin
    return g.CameraModel(K=K, width=W, height=H, lidar_from_vehicle=lfv,
                         camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.5, 0.3, 5.0))


def _seg():
    labels = np.repeat(np.arange(W) // 40, H).reshape(W, H).T.astype(np.int64)   # 4 vertical bands
    labels[:, 150:] = -1                                                          # unsegmented strip
    sim = np.broadcast_to(np.linspace(0, 1, W, dtype=np.float32), (H, W)).copy()
    valid = labels >= 0
    valid[:5] = False                                                             # top rows not valid
    return labels, sim, valid


def _points_at_pixels(cam, uv, depth):
    """LiDAR-frame points that project exactly onto pixel centres ``uv`` at camera depth ``depth``."""
    pc = g.pixel_rays(uv, cam) * depth[:, None]
    return tf.transform_points(cam.lidar_from_vehicle @ cam.vehicle_from_camera, pc)


def test_transfer_labels_values_and_counts_add_up():
    cam = _cam()
    labels, sim, valid = _seg()
    uv_lab = np.array([[10.0, 50.0], [50.0, 60.0], [90.0, 30.0], [130.0, 80.0], [140.0, 89.0]])
    p_lab = _points_at_pixels(cam, uv_lab, np.array([5.0, 8.0, 12.0, 20.0, 3.0]))
    p_unseg = _points_at_pixels(cam, np.array([[155.0, 50.0], [20.0, 2.0]]), np.array([6.0, 6.0]))
    p_out = _points_at_pixels(cam, np.array([[-3.0, 50.0], [80.0, 95.0], [170.0, 10.0]]), np.full(3, 6.0))
    p_behind = tf.transform_points(cam.lidar_from_vehicle, [[-5.0, 0.0, 1.0], [-1.0, 3.0, 0.0]])
    p_invalid = np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 1.0]])
    pts = np.concatenate([p_lab, p_unseg, p_out, p_behind, p_invalid])
    pts = np.c_[pts, np.ones(len(pts))]                                # intensity column is ignored
    r = L.transfer_labels(pts, (labels, sim, valid), cam)
    assert r.counts == {"n_in": 14, "labelled": 5, "invalid": 2, "behind": 2, "outside": 3, "unsegmented": 2}
    c = r.counts
    assert c["n_in"] == c["invalid"] + c["behind"] + c["outside"] + c["unsegmented"] + c["labelled"]
    assert r.labels[:5].tolist() == [0, 1, 2, 3, 3]
    assert np.all(r.labels[5:] == -1) and np.isnan(r.similarity[5:]).all()
    np.testing.assert_allclose(r.similarity[:5], sim[uv_lab[:, 1].astype(int), uv_lab[:, 0].astype(int)], rtol=1e-6)
    np.testing.assert_allclose(r.uv[:5], uv_lab, atol=1e-6)
    assert r.labelled.tolist() == [True] * 5 + [False] * 9


def test_transfer_labels_counts_invariant_random_and_empty():
    cam = _cam()
    labels, sim, valid = _seg()
    pts = RNG.uniform(-30, 30, (5000, 3))
    r = L.transfer_labels(pts, labels, cam)          # bare label array: valid = labels >= 0
    c = r.counts
    assert c["n_in"] == 5000 == sum(v for k, v in c.items() if k != "n_in")
    assert min(c["labelled"], c["behind"], c["outside"]) > 0
    assert np.all((r.labels >= 0) == r.labelled)
    r0 = L.transfer_labels(np.zeros((0, 3)), labels, cam)
    assert r0.counts["n_in"] == 0 and r0.labels.shape == (0,)
    with pytest.raises(ValueError, match="expected shape"):
        L.transfer_labels(pts, labels[:10], cam)
    with pytest.raises(ValueError, match="segmentation valid"):
        L.transfer_labels(pts, {"labels": labels, "valid": valid[:, :5]}, cam)
    # a Segmentation-like object with attributes works like the tuple
    seg = type("Seg", (), {"labels": labels, "similarity": sim, "valid": valid})()
    assert L.transfer_labels(pts, seg, cam).counts == L.transfer_labels(pts, (labels, sim, valid), cam).counts


def test_local_ground_on_slope_under_vegetation():
    xy = RNG.uniform(-10, 10, (40000, 2))
    ground = 0.1 * xy[:, 0] + 0.05 * xy[:, 1]                        # a tilted plane
    z = ground + RNG.normal(0, 0.01, len(xy))
    bush = np.hypot(xy[:, 0] - 3, xy[:, 1] + 2) < 1.2                 # a 1.2 m radius bush, 1-2 m tall,
    z[bush] += RNG.uniform(1.0, 2.0, bush.sum())                      # no ground returns under it
    p = np.c_[xy, z]
    est = L.local_ground(p, cell=0.5, radius=2.0, percentile=10)
    err = est - ground
    inner = np.abs(xy).max(axis=1) < 8.0                               # the opening is biased at the borders
    # the opening keeps the slope: errors within a cell's own slope (0.5 m x 0.15) plus noise
    assert np.abs(np.median(err[inner])) < 0.05 and np.percentile(np.abs(err[inner]), 99) < 0.15
    assert np.percentile(np.abs(err[bush]), 99) < 0.15                # not lifted onto the bush
    assert L.local_ground(np.zeros((0, 3))).shape == (0,)


def test_height_stats_known_values_and_order():
    # one cell, label 0: heights 0, 0.1, 0.2 above a flat floor (label 1, z = 0, many points)
    floor = np.c_[RNG.uniform(0.01, 0.49, (100, 2)), np.zeros(100)]
    stack = np.array([[0.25, 0.25, 0.1], [0.3, 0.3, 0.2], [0.2, 0.2, 0.3]])
    pts = np.concatenate([floor, stack])
    lab = np.r_[np.ones(100, int), np.zeros(3, int)]
    s = L.height_stats(pts, lab, reference="vehicle", min_points=3)
    assert s[0]["n_points"] == 3 and s[0]["n_cells"] == 1
    np.testing.assert_allclose(s[0]["cell_mean"], [0.2], atol=1e-12)
    np.testing.assert_allclose(s[0]["cell_var"], [np.var([0.1, 0.2, 0.3])], atol=1e-12)
    np.testing.assert_allclose(s[1]["cell_var"], [0.0], atol=1e-12)
    s = L.height_stats(pts, lab, ids=[1, 0, 7], min_points=4)
    assert s[0]["n_cells"] == 0 and s[7]["n_points"] == 0 and s[1]["n_cells"] == 1
    assert list(s) == [1, 0, 7]
    lab2 = lab.copy()
    lab2[:50] = -1                                                    # -1 ignored
    assert L.height_stats(pts, lab2)[1]["n_points"] == 50
    with pytest.raises(ValueError, match="reference"):
        L.height_stats(pts, lab, reference="sea")


def test_height_stats_separates_road_grass_bush():
    n = 30000
    xy = RNG.uniform(-10, 10, (n, 2))
    lab = np.where(np.abs(xy[:, 1]) < 2, 0, np.where(np.abs(xy[:, 1]) < 6, 1, 2))   # road, grass, bush
    z = np.where(lab == 0, RNG.normal(0, 0.003, n), np.where(lab == 1, RNG.uniform(0, 0.2, n), 0.0))
    bush_top = (lab == 2) & (RNG.random(n) < 0.7)
    z[bush_top] = RNG.uniform(0.3, 1.5, bush_top.sum())
    s = L.height_stats(np.c_[xy, z], lab)
    med_var = [np.median(s[i]["cell_var"]) for i in range(3)]
    med_h = [np.median(s[i]["cell_mean"]) for i in range(3)]
    assert med_var[0] < med_var[1] < med_var[2]
    assert med_h[0] < med_h[1] < med_h[2]


def test_plot_height_boxes_colours_and_labels():
    stats = {3: {"cell_mean": np.array([0.1, 0.2, 0.3]), "cell_var": np.array([0.01, 0.02])},
             4: {"cell_mean": np.array([1.0, 2.0]), "cell_var": np.array([0.3])},
             9: {"cell_mean": np.zeros(0), "cell_var": np.zeros(0)}}
    pal = np.zeros((10, 3), np.uint8)
    pal[3], pal[4] = (0, 102, 0), (0, 255, 0)
    names = {3: "grass", 4: "tree", 9: "empty"}
    fig = plots.plot_height_boxes(stats, pal, names)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["grass", "tree", "empty"]
    faces = [p.get_facecolor()[:3] for p in ax.patches]
    np.testing.assert_allclose(faces[0], np.array([0, 102, 0]) / 255, atol=1e-6)
    np.testing.assert_allclose(faces[1], np.array([0, 1.0, 0]), atol=1e-6)
    fig2 = plots.plot_height_figure(stats, pal, names, truth=stats, truth_colors=pal, truth_names=names, log_var=True)
    assert len(fig2.axes) == 4 and fig2.axes[2].get_yscale() == "log" and fig2.axes[0].get_yscale() == "linear"
    import matplotlib.pyplot as plt
    plt.close("all")


@pytest.fixture(scope="module")
def synth_b(tmp_path_factory):
    from offroadlib.data.manifest import load_manifest
    from offroadlib.data.synth import generate  # a project module: a failing import fails the test, never skips it
    return load_manifest(generate("B", 3, 0, tmp_path_factory.mktemp("synB"), 160, 90, progress=False))


def test_synthetic_lidar_height_order_on_true_classes(synth_b):
    m = synth_b
    names = {c.name: c.id for c in m.classes}
    pooled: dict = {}
    for f in m.frames:
        p = m.load_lidar(f)
        lab = m.load_lidar_labels(f, len(p)).astype(np.int64)
        lab[np.isin(lab, m.ignore_ids)] = -1
        for i, st in L.height_stats(p, lab).items():      # per scan, LiDAR frame (z up), local ground
            for k in ("cell_var", "cell_mean"):
                pooled.setdefault(i, {}).setdefault(k, []).append(st[k])
    stats = {i: {k: np.concatenate(v) for k, v in d.items()} for i, d in pooled.items()}
    stats = {i: s for i, s in stats.items() if s["cell_var"].size >= 10}
    med_var = {i: float(np.median(s["cell_var"])) for i, s in stats.items()}
    mean_h = {i: float(np.mean(s["cell_mean"])) for i, s in stats.items()}
    road = names["paved_road"]
    assert road in med_var, f"no paved road cells in {sorted(med_var)}"
    assert min(med_var, key=med_var.get) == road, med_var
    top = max(mean_h, key=mean_h.get)
    assert top in (names["tree"], names["bush"]), mean_h
    assert mean_h[top] > mean_h[road] + 0.3


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 400), pitch=st.floats(-20, 30),
       k1=st.floats(-0.3, 0.1))
def test_transfer_counts_property(seed, n, pitch, k1):
    """Any scan, camera tilt and distortion: the bins add up, and labelled points carry the label and
    similarity of the pixel nearest their projection."""
    rng = np.random.default_rng(seed)
    cam = g.CameraModel(K=np.array([[90.0, 0, 79.5], [0, 90.0, 44.5], [0, 0, 1]]), width=W, height=H,
                        distortion=[k1, 0, 0, 0, 0], lidar_from_vehicle=np.eye(4),
                        camera_from_vehicle=g.camera_from_vehicle_looking_forward(1.5, 0.0, pitch))
    labels = rng.integers(-1, 5, (H, W))
    sim = rng.random((H, W)).astype(np.float32)
    pts = rng.normal(0, 10, (n, 3))
    pts[: n // 10] = 0.0                                           # some no-return points
    r = L.transfer_labels(pts, (labels, sim, None), cam)
    c = r.counts
    assert c["n_in"] == n == c["invalid"] + c["behind"] + c["outside"] + c["unsegmented"] + c["labelled"]
    assert c["invalid"] >= n // 10
    m = r.labelled
    col, row = np.rint(r.uv[m, 0]).astype(int), np.rint(r.uv[m, 1]).astype(int)
    assert np.array_equal(r.labels[m], labels[row, col]) and np.all(r.labels[m] >= 0)
    assert np.array_equal(r.similarity[m], sim[row, col])
    assert np.all(r.labels[~m] == -1)
