"""Tests for the synthetic world generator (offroadlib.data.synth), at small sizes."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offroadlib.data.manifest import load_manifest
from offroadlib.data.synth import generate, generate_from_recipe
from offroadlib.data.synth.styles import CLASS_IDS, SKY_ID

KW = dict(width=160, height=90, beams=16, azimuths=360, annotated_fraction=0.4, test_fraction=0.4,
          anchors_per_frame=12, progress=False)


@pytest.fixture(scope="module")
def data_a(tmp_path_factory) -> Path:
    return generate("A", 5, 0, tmp_path_factory.mktemp("a1"), **KW)


@pytest.fixture(scope="module")
def data_c(tmp_path_factory) -> Path:
    return generate("C", 6, 2, tmp_path_factory.mktemp("c"), **dict(KW, beams=24, azimuths=512))


def test_manifest_round_trip(data_a):
    m = load_manifest(data_a)
    assert m.dataset == "synthetic" and m.subset == "A" and len(m.frames) == 5
    assert m.calibration.image_size == (160, 90)
    K = m.calibration.K_array()
    assert K[0, 2] == pytest.approx(79.5) and K[1, 2] == pytest.approx(44.5)
    cam = m.calibration.transform("camera_from_vehicle")
    lid = m.calibration.transform("lidar_from_vehicle")
    # camera 1.6 m up looking forward, pitched down; LiDAR 1.9 m up
    v_cam = np.linalg.inv(cam)
    assert v_cam[2, 3] == pytest.approx(1.6) and np.linalg.inv(lid)[2, 3] == pytest.approx(1.9)
    forward = v_cam[:3, 2]                       # camera z axis in the vehicle frame
    assert forward[0] > 0.98 and -0.2 < forward[2] < -0.02
    names = {c.name for c in m.classes}
    assert {"paved_road", "hard_earth", "soft_earth", "grass", "bush", "tree", "stones", "mud"} <= names
    assert len({tuple(c.color) for c in m.classes}) == len(m.classes)
    assert m.ignore_ids == [SKY_ID]
    splits = [f.split for f in m.frames]
    assert splits.count("train") == 2 and splits.count("test") == 2 and splits.count(None) == 1
    for f in m.frames:
        assert (len(f.anchors) > 0) == (f.split is not None)
        img, mask = m.load_image(f), m.load_mask(f)
        assert img.shape == (90, 160, 3) and mask.shape == (90, 160)
        depth = m.load_depth(f)
        np.testing.assert_array_equal(depth > 0, mask != SKY_ID)     # z-depth everywhere but the sky
        assert 0.5 < depth[-1, 80] < 6.0                              # bottom centre: road a few metres ahead
        pts = m.load_lidar(f)
        assert pts.shape[1] == 4 and m.load_lidar_labels(f, pts.shape[0]).shape == (pts.shape[0],)
    # the drive: about 1 m per frame, on the terrain
    pos = np.stack([m.pose(f)[:3, 3] for f in m.frames])
    step = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    assert np.all((step > 0.8) & (step < 1.2))
    from skimage import io as skio
    gt = skio.imread(m.resolve(m.ground_truth_map.path))
    ox, oy = m.ground_truth_map.origin
    res = m.ground_truth_map.resolution
    r = ((pos[:, 1] - oy) / res).astype(int)
    c = ((pos[:, 0] - ox) / res).astype(int)
    assert set(gt[r, c].tolist()) <= {CLASS_IDS["paved_road"], CLASS_IDS["hard_earth"], CLASS_IDS["mud"]}


def test_same_seed_same_bytes(data_a, tmp_path):
    again = generate("A", 5, 0, tmp_path / "a2", **KW)
    files = sorted(p.relative_to(data_a.parent) for p in data_a.parent.rglob("*") if p.is_file())
    assert len(files) == 1 + 1 + 5 * 5
    for rel in files:
        assert (data_a.parent / rel).read_bytes() == (again.parent / rel).read_bytes(), rel
    other = generate("A", 2, 1, tmp_path / "a3", **KW)
    assert (other.parent / "images/000001.png").read_bytes() != (data_a.parent / "images/000001.png").read_bytes()


def _world_points(m):
    lid_v = m.calibration.transform("lidar_from_vehicle")
    pts, lab = [], []
    for f in m.frames:
        p = m.load_lidar(f)
        w = m.pose(f) @ np.linalg.inv(lid_v)
        pts.append(p[:, :3] @ w[:3, :3].T + w[:3, 3])
        lab.append(m.load_lidar_labels(f, len(p)))
    return np.concatenate(pts), np.concatenate(lab)


def _plane_residual_var(xy: np.ndarray, z: np.ndarray, inv: np.ndarray, n: int) -> np.ndarray:
    """Per-group variance of z about its least-squares plane (groups ``inv`` of size ``n``)."""
    cnt = np.bincount(inv, minlength=n).astype(float)
    mx = np.bincount(inv, xy[:, 0], n) / cnt
    my = np.bincount(inv, xy[:, 1], n) / cnt
    mz = np.bincount(inv, z, n) / cnt
    x, y, zz = xy[:, 0] - mx[inv], xy[:, 1] - my[inv], z - mz[inv]
    s = lambda a: np.bincount(inv, a, n)
    A = np.stack([np.stack([s(x * x), s(x * y)], -1), np.stack([s(x * y), s(y * y)], -1)], -2)
    A += 1e-4 * np.eye(2) * cnt[:, None, None]
    b = np.stack([s(x * zz), s(y * zz)], -1)
    coef = np.linalg.solve(A, b[..., None])[..., 0]
    sse = s(zz * zz) - (coef * b).sum(1)
    return np.maximum(sse, 0) / cnt


def test_lidar_class_height_statistics(data_a, data_c):
    """Height above local ground (lowest point of a 2 m cell) and height variance about the local plane
    (0.5 m cells, one class) by class: paved road smoothest, bushes and trees tallest and roughest."""
    stats = {}
    for path in (data_a, data_c):
        xyz, lab = _world_points(load_manifest(path))
        cell = np.floor(xyz[:, :2] / 2.0).astype(np.int64)
        _, inv = np.unique(cell, axis=0, return_inverse=True)
        ground = np.full(inv.max() + 1, np.inf)
        np.minimum.at(ground, inv, xyz[:, 2])
        hag = xyz[:, 2] - ground[inv]
        fine = np.floor(xyz[:, :2] / 0.5).astype(np.int64)
        key = np.concatenate([fine, lab[:, None]], 1)
        _, finv, fcnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        var_cell = _plane_residual_var(xyz[:, :2], xyz[:, 2], finv, len(fcnt))
        cell_lab = np.zeros(len(fcnt), np.int64)
        cell_lab[finv] = lab
        for name, cid in CLASS_IDS.items():
            sel = lab == cid
            good = (cell_lab == cid) & (fcnt >= 4)
            if sel.sum() >= 50 and good.sum() >= 5:
                h, v = stats.get(name, ([], []))
                stats[name] = (h + [hag[sel]], v + [var_cell[good]])
    mean_h = {k: float(np.mean(np.concatenate(h))) for k, (h, v) in stats.items()}
    var = {k: float(np.median(np.concatenate(v))) for k, (h, v) in stats.items()}
    assert {"paved_road", "grass", "bush", "tree", "soft_earth"} <= set(mean_h), mean_h
    ground_cls = [k for k in mean_h if k not in ("bush", "tree")]
    assert min(mean_h["bush"], mean_h["tree"]) > max(mean_h[k] for k in ground_cls) + 0.3, mean_h
    assert mean_h["tree"] > mean_h["bush"], mean_h
    assert var["paved_road"] == min(var.values()), var
    assert var["paved_road"] < 0.5 * min(var["grass"], var["soft_earth"]), var
    assert min(var["bush"], var["tree"]) > max(var[k] for k in ground_cls), var


def _project_check(m) -> float:
    K = m.calibration.K_array()
    cal = m.calibration
    cam_l = cal.transform("camera_from_vehicle") @ np.linalg.inv(cal.transform("lidar_from_vehicle"))
    agree, total = 0, 0
    w, h = m.calibration.image_size
    for f in m.frames:
        p = m.load_lidar(f)[:, :3].astype(np.float64)
        lab = m.load_lidar_labels(f, len(p))
        pc = p @ cam_l[:3, :3].T + cam_l[:3, 3]
        front = pc[:, 2] > 0.5
        uvw = pc[front] @ K.T
        u = np.round(uvw[:, 0] / uvw[:, 2]).astype(int)
        v = np.round(uvw[:, 1] / uvw[:, 2]).astype(int)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        mask = m.load_mask(f)
        agree += int((mask[v[inside], u[inside]] == lab[front][inside]).sum())
        total += int(inside.sum())
    assert total > 500
    return agree / total


def test_lidar_projects_onto_same_class(data_a, data_c):
    for path in (data_a, data_c):
        assert _project_check(load_manifest(path)) >= 0.8


def test_anchors_pure_and_permuted(data_a, data_c):
    for path in (data_a, data_c):
        m = load_manifest(path)
        maps = []
        for f in m.frames_with_anchors():
            mask = m.load_mask(f)
            mp = {}
            for b, lab in zip(f.anchor_boxes(), f.anchor_labels()):
                x, y, bw, bh = b.astype(int)
                assert bw == bh == 8                      # 32 px at 640 wide -> 8 px at 160 wide
                crop = mask[y:y + bh, x:x + bw].ravel()
                vals, cnt = np.unique(crop, return_counts=True)
                assert cnt.max() / crop.size >= 0.9 and SKY_ID not in vals
                cls = int(vals[cnt.argmax()])
                assert mp.setdefault(cls, int(lab)) == int(lab)   # one label per class within a frame
            assert len(set(mp.values())) == len(mp) >= 2
            maps.append(mp)
        shared = set.intersection(*(set(mp) for mp in maps))
        assert len(shared) >= 2
        assert len({tuple(mp[c] for c in sorted(shared)) for mp in maps}) >= 2   # not a constant mapping


def test_recipes_and_errors(tmp_path):
    root = Path(__file__).resolve().parents[1] / "data_manifests"
    from offroadlib.io import read_yaml
    for s, seed in zip("ABC", (0, 1, 2)):
        r = read_yaml(root / f"synthetic_{s}.yaml")
        assert r["subset"] == s and r["seed"] == seed and r["frames"] == 100 and r["width"] == 640
        assert set(r["drives"]) == {"val", "test"} and len({seed, r["drives"]["val"]["seed"], r["drives"]["test"]["seed"]}) == 3
    p = generate_from_recipe(root / "synthetic_B.yaml", tmp_path / "b", frames=2, width=64, height=36, beams=8,
                             azimuths=64, progress=False, drives=None)
    m = load_manifest(p)
    assert m.subset == "B" and len(m.frames) == 2 and m.calibration.image_size == (64, 36)
    from offroadlib.errors import OffroadError
    with pytest.raises(OffroadError):
        generate("D", 2, 0, tmp_path / "d")
    (tmp_path / "bad.yaml").write_text("subset: A\nfrmes: 3\n")
    with pytest.raises(OffroadError, match="frmes"):
        generate_from_recipe(tmp_path / "bad.yaml", tmp_path / "x")


def test_drives_are_other_worlds_with_their_own_splits(tmp_path):
    """Splits by place: the val and test drives are other worlds; the manifest records split and drive."""
    from offroadlib.errors import OffroadError
    from offroadlib.data.splits import frames_of, split_counts
    from offroadlib.data.synth import generate_drives

    p = generate_drives("A", 6, 0, tmp_path / "a", {"val": {"seed": 1, "frames": 2}, "test": {"seed": 2, "frames": 3}},
                        width=64, height=36, annotated_fraction=2 / 6, test_fraction=2 / 6, lidar=False, progress=False)
    m = load_manifest(p)
    assert len(m.frames) == 6 + 2 + 3 and len({f.id for f in m.frames}) == len(m.frames)
    assert {f.sequence for f in m.frames} == {"A0", "A1", "A2"}
    assert {f.sequence for f in frames_of(m, "train")} == {"A0"} and {f.sequence for f in frames_of(m, "val")} == {"A1"}
    assert {f.sequence for f in frames_of(m, "test", "new_drive")} == {"A2"}
    assert {f.sequence for f in frames_of(m, "test", "same_drive")} == {"A0"}
    c = split_counts(m)
    assert c["train"] == 2 and c["same_drive"] == 2 and c["val"] >= 1 and c["new_drive"] >= 1
    single = load_manifest(tmp_path / "a" / "test" / "manifest.yaml")   # the test drive alone, with its own map
    assert single.ground_truth_map is not None and len(single.frames) == 3
    a = m.load_image(m.frame("test-000000"))
    np.testing.assert_array_equal(a, single.load_image(single.frames[0]))
    # another world: the test drive's first frame is not the training drive's first frame
    assert np.abs(a.astype(int) - m.load_image(m.frames[0]).astype(int)).mean() > 5
    with pytest.raises(OffroadError, match="another world"):
        generate_drives("A", 2, 0, tmp_path / "x", {"test": {"seed": 0, "frames": 2}}, width=32, height=32, lidar=False,
                        progress=False)
    with pytest.raises(OffroadError, match="unknown drive"):
        generate_drives("A", 2, 0, tmp_path / "x", {"train2": {"seed": 3, "frames": 2}}, width=32, height=32)


def test_subsets_differ_in_appearance(data_a, data_c):
    """Domain shift: the colour statistics of ground pixels differ between A and C."""
    stats = []
    for path in (data_a, data_c):
        m = load_manifest(path)
        px = np.concatenate([m.load_image(f)[m.load_mask(f) != SKY_ID] for f in m.frames]).astype(float)
        stats.append(px.mean(0))
    assert np.abs(stats[0] - stats[1]).max() > 10


def test_cli_writes_a_valid_manifest(tmp_path, capsys):
    from offroadlib.cli import main
    rc = main(["synth", "--subset", "C", "--frames", "2", "--seed", "3", "--out", str(tmp_path / "c"), "--width", "64",
               "--height", "36", "--beams", "8", "--azimuths", "64", "--quiet"])
    assert rc == 0 and "wrote" in capsys.readouterr().out
    m = load_manifest(tmp_path / "c" / "manifest.yaml")
    assert m.subset == "C" and len(m.frames) == 2
    assert main(["synth", "--frames", "2", "--out", str(tmp_path / "x")]) == 1      # no subset, no recipe
