"""Tests for offroadlib.method.cluster: K-means centres, argmax-cosine assignment, save/load."""
import numpy as np
import pytest
import torch

from offroadlib.method.cluster import assign, fit_centres, load_centres, save_centres
from offroadlib.errors import OffroadError


def _blobs(seed=0, n=30, d=8, k=3):
    rng = np.random.default_rng(seed)
    dirs = np.eye(d)[:k] * 5
    x = np.concatenate([rng.normal(dirs[i], 0.2, (n, d)) for i in range(k)])
    return x, np.repeat(np.arange(k), n)


def test_fit_centres_unit_rows_recover_blobs_and_seeded():
    x, y = _blobs()
    c = fit_centres(x, k=3, seed=1)
    assert c.shape == (3, 8) and c.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1, atol=1e-6)
    lab, _, _ = assign(x, c)
    # each blob lands in exactly one cluster, and the three clusters are distinct
    assert all(len(set(lab[y == i])) == 1 for i in range(3)) and len(set(lab)) == 3
    np.testing.assert_array_equal(c, fit_centres(x, k=3, seed=1))
    # each centre points at a blob direction
    assert np.sort(c[:, :3].max(axis=1)).min() > 0.95


def test_fit_centres_errors():
    x, _ = _blobs()
    with pytest.raises(OffroadError, match="distinct"):
        fit_centres(np.repeat(x[:2], 10, axis=0), k=3)
    with pytest.raises(OffroadError, match="k must be"):
        fit_centres(x, k=1)
    bad = x.copy(); bad[0, 0] = np.nan
    with pytest.raises(OffroadError, match="NaN"):
        fit_centres(bad, k=3)
    with pytest.raises(ValueError, match="expected shape"):
        fit_centres(x[:, 0], k=3)


def test_fit_centres_exact_k_distinct_rows_no_nan():
    # exactly k distinct rows, many duplicates: every centre must be finite and unit
    x = np.repeat(np.eye(4, dtype=np.float32), [50, 1, 1, 1], axis=0)
    c = fit_centres(x, k=4, seed=0, n_init=10)
    assert np.all(np.isfinite(c))
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1, atol=1e-6)
    lab, sim, _ = assign(np.eye(4), c)
    assert sorted(lab.tolist()) == [0, 1, 2, 3]
    np.testing.assert_allclose(sim, 1, atol=1e-6)


def _slow_assign(z, c):
    zn = z / np.linalg.norm(z, axis=1, keepdims=True)
    cn = c / np.linalg.norm(c, axis=1, keepdims=True)
    s = zn @ cn.T
    srt = np.sort(s, axis=1)
    return s.argmax(1), srt[:, -1], srt[:, -1] - srt[:, -2]


def test_assign_matches_reference_in_chunks_and_argmax_not_argmin():
    rng = np.random.default_rng(3)
    z, c = rng.normal(size=(1001, 5)), rng.normal(size=(6, 5))
    lab, sim, mar = assign(z, c, chunk=97)
    rl, rs, rm = _slow_assign(z, c)
    np.testing.assert_array_equal(lab, rl)
    np.testing.assert_allclose(sim, rs, atol=1e-5)
    np.testing.assert_allclose(mar, rm, atol=1e-5)
    assert lab.dtype == np.int64 and (mar >= 0).all()
    # the row identical to a centre gets that centre (argmax), not the least similar one
    lab2, sim2, _ = assign(c[[4]], c)
    assert lab2.tolist() == [4] and abs(sim2[0] - 1) < 1e-6


def test_assign_torch_in_torch_out_and_empty_and_k1():
    z = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    lab, sim, mar = assign(z, np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert isinstance(lab, torch.Tensor) and lab.tolist() == [1, 0]
    lab0, sim0, mar0 = assign(np.zeros((0, 2)), np.eye(2))
    assert lab0.shape == (0,) and sim0.shape == (0,)
    _, s1, m1 = assign(np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]))
    assert abs(m1[0] - 2.0) < 1e-6  # K = 1: second best taken as -1
    with pytest.raises(ValueError):
        assign(np.zeros((3, 2)), np.eye(3))


def test_save_load_roundtrip(tmp_path):
    c = fit_centres(_blobs()[0], k=3)
    p = save_centres(tmp_path / "c.npz", c, {"k": 3, "seed": 0, "note": "train anchors"})
    c2, meta = load_centres(p)
    np.testing.assert_array_equal(c, c2)
    assert meta == {"k": 3, "seed": 0, "note": "train anchors"}
    with pytest.raises(OffroadError, match="not found"):
        load_centres(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(OffroadError, match="not a centres file"):
        load_centres(tmp_path / "other.npz")


def test_empty_cluster_guard(monkeypatch):
    """A K-means result with an empty cluster and a NaN centre is repaired, never returned as NaN."""
    import sklearn.cluster

    class FakeKMeans:
        def __init__(self, **kw):
            pass

        def fit(self, x):
            self.cluster_centers_ = np.array([[1.0, 0.0, 0.0], [np.nan, np.nan, np.nan], [0.0, 1.0, 0.0]])
            self.labels_ = np.array([0, 0, 2, 2, 0])
            return self

    monkeypatch.setattr(sklearn.cluster, "KMeans", FakeKMeans)
    x = np.array([[1, 0, 0], [1, 0.1, 0], [0, 1, 0], [0, 1, 0.1], [0.2, 0, 1.0]])
    c = fit_centres(x, k=3)
    assert np.all(np.isfinite(c))
    # the replacement is the row worst explained by its centre: [0.2, 0, 1]
    np.testing.assert_allclose(c[1], x[4] / np.linalg.norm(x[4]), atol=1e-6)


@pytest.mark.parametrize("device", ["cpu"] + (["cuda"] if torch.cuda.is_available() else []))
def test_assign_devices_match_numpy(device):
    rng = np.random.default_rng(7)
    z, c = rng.normal(size=(500, 16)).astype(np.float32), rng.normal(size=(6, 16)).astype(np.float32)
    lab_np, sim_np, mar_np = assign(z, c)
    lab, sim, mar = assign(torch.as_tensor(z, device=device), torch.as_tensor(c, device=device), chunk=128)
    assert lab.device.type == device
    np.testing.assert_array_equal(lab.cpu().numpy(), lab_np)
    np.testing.assert_allclose(sim.cpu().numpy(), sim_np, atol=1e-5)
    np.testing.assert_allclose(mar.cpu().numpy(), mar_np, atol=1e-5)
