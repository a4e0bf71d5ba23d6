"""Clustering of anchor features: K-means centres and argmax-cosine assignment.

The paper encodes every training anchor, runs K-means with K clusters (K = 6, stable for K >= 4)
and labels a window with the most similar centre. The paper writes ``argmin_c exp(z . c)``; that
is a typo: the label is the centre of HIGHEST cosine similarity (:func:`assign` takes the argmax).

Features from the encoder are unit vectors, so :func:`fit_centres` L2-normalises the rows before
K-means (for unit rows, squared Euclidean distance is ``2 - 2 cos``, so K-means on the sphere is
close to spherical K-means) and re-normalises the centres after. K-means is fitted on the anchors
of the TRAINING frames only (the authors' code fits on the evaluated set; we do not).
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from ..checks import check_shape
from ..errors import fail
from ..io import write_npz

__all__ = ["fit_centres", "assign", "normalize_rows", "save_centres", "load_centres"]

_EPS = 1e-12
SINGLE_THREAD_MAX = 20_000_000  # feature values up to which K-means runs single-threaded


def normalize_rows(x: np.ndarray) -> np.ndarray:
    """L2-normalise the rows of ``x`` ``(N, D)`` (all-zero rows stay zero); returns float32."""
    x = np.asarray(x, dtype=np.float32)
    n = np.linalg.norm(x, axis=1, keepdims=True)
    return x / np.maximum(n, _EPS)


def fit_centres(features: np.ndarray, k: int = 6, seed: int = 0, n_init: int = 10) -> np.ndarray:
    """K-means centres of anchor features, as unit rows.

    Args:
        features: ``(N, D)`` anchor features (normalised here before K-means).
        k: number of clusters K (>= 2).
        seed: ``random_state`` of scikit-learn's K-means (same seed, same centres).
        n_init: K-means restarts (>= 10 recommended; the best inertia is kept).

    Returns:
        ``(K, D)`` float32 centres with unit rows, ordered as K-means returns them.

    Raises:
        OffroadError: ``k < 2``, ``n_init < 1``, non-finite features, or ``k`` larger than the
            number of distinct feature rows (K-means cannot place K distinct centres).

    An empty cluster (possible in degenerate data) never yields a NaN centre: it is replaced by the
    feature row least similar to its own centre, and every centre is re-normalised.

    Examples:
        >>> rng = np.random.default_rng(0)
        >>> f = np.concatenate([rng.normal([5, 0], 0.1, (20, 2)), rng.normal([0, 5], 0.1, (20, 2))])
        >>> c = fit_centres(f, k=2, seed=0)
        >>> c.shape, bool(np.allclose(np.linalg.norm(c, axis=1), 1))
        ((2, 2), True)
        >>> sorted(np.round(np.abs(c[:, 0])).tolist())
        [0.0, 1.0]
    """
    from sklearn.cluster import KMeans

    f = np.asarray(features)
    check_shape(f, ("N", "D"), "features")
    if int(k) < 2:
        raise fail(f"k must be >= 2 clusters, got {k}")
    if int(n_init) < 1:
        raise fail(f"n_init must be >= 1, got {n_init}")
    if not np.all(np.isfinite(f)):
        raise fail("features contain NaN or inf")
    x = normalize_rows(f)
    n_distinct = int(np.unique(x, axis=0).shape[0]) if x.shape[0] else 0
    if k > n_distinct:
        raise fail(f"k = {k} clusters but only {n_distinct} distinct anchor features "
                   f"({x.shape[0]} anchors): annotate more anchors or lower k")
    # Anchor sets are small (thousands of rows): one thread avoids OpenMP/BLAS barrier stalls that
    # made this fit 20x slower on a loaded 2-core machine (7.4 s vs 0.33 s for 1500 x 128, K = 6).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1 if x.size <= SINGLE_THREAD_MAX else None):
        km = KMeans(n_clusters=int(k), n_init=int(n_init), random_state=int(seed)).fit(x)
    centres = np.asarray(km.cluster_centers_, dtype=np.float32)
    counts = np.bincount(km.labels_, minlength=k)
    norms = np.linalg.norm(centres, axis=1)
    bad = (counts == 0) | (norms < 1e-6) | ~np.all(np.isfinite(centres), axis=1)
    if bad.any():
        # Replace each bad centre by the row that its current centre explains worst.
        sim = x @ normalize_rows(np.nan_to_num(centres)).T
        worst = np.argsort(sim[np.arange(len(x)), km.labels_])[: int(bad.sum())]
        centres[np.flatnonzero(bad)] = x[worst]
    return normalize_rows(centres)


def assign(z: np.ndarray | torch.Tensor, centres: np.ndarray | torch.Tensor, chunk: int = 262144):
    """Label each feature with its most similar centre (argmax cosine similarity).

    Args:
        z: ``(N, D)`` features, numpy or torch (any device); rows are normalised here, so the
            similarity is a true cosine even for features that are not unit.
        centres: ``(K, D)`` centres (normalised here too).
        chunk: rows per chunk (memory stays ``O(chunk * K)`` for millions of rows).

    Returns:
        ``(labels (N,) int64, similarity (N,) float32 best cosine, margin (N,) float32 best minus
        second best)``, numpy arrays for numpy input, torch tensors on ``z``'s device for torch
        input. With ``K = 1`` the second best is taken as -1 (the lowest cosine), so margin =
        best + 1.

    Examples:
        >>> c = np.array([[1.0, 0.0], [0.0, 1.0]])
        >>> lab, sim, mar = assign(np.array([[2.0, 1.0], [0.0, 3.0]]), c)
        >>> lab.tolist(), [round(float(v), 3) for v in sim], [round(float(v), 3) for v in mar]
        ([0, 1], [0.894, 1.0], [0.447, 1.0])
    """
    is_np = not isinstance(z, torch.Tensor)
    zt = torch.as_tensor(np.asarray(z, dtype=np.float32)) if is_np else z
    check_shape(zt, ("N", "D"), "z")
    ct = torch.as_tensor(centres).to(device=zt.device, dtype=torch.float32)
    check_shape(ct, ("K", zt.shape[1]), "centres")
    if ct.shape[0] < 1:
        raise fail("centres is empty (K = 0)")
    ct = torch.nn.functional.normalize(ct, dim=1)
    n = zt.shape[0]
    labels = torch.empty(n, dtype=torch.int64, device=zt.device)
    sim = torch.empty(n, dtype=torch.float32, device=zt.device)
    margin = torch.empty(n, dtype=torch.float32, device=zt.device)
    with torch.no_grad():
        for s in range(0, n, max(1, int(chunk))):
            zc = torch.nn.functional.normalize(zt[s:s + chunk].to(torch.float32), dim=1)
            cos = zc @ ct.T                                    # (n_chunk, K)
            if ct.shape[0] >= 2:
                top = torch.topk(cos, 2, dim=1)
                best, second, idx = top.values[:, 0], top.values[:, 1], top.indices[:, 0]
            else:
                best, idx = cos[:, 0], torch.zeros(len(cos), dtype=torch.int64, device=zt.device)
                second = torch.full_like(best, -1.0)
            labels[s:s + chunk], sim[s:s + chunk], margin[s:s + chunk] = idx, best, best - second
    if is_np:
        return labels.numpy(), sim.numpy(), margin.numpy()
    return labels, sim, margin


def save_centres(path: str | Path, centres: np.ndarray, meta: Optional[dict[str, Any]] = None) -> Path:
    """Atomically save centres ``(K, D)`` and a JSON-able ``meta`` dict as ``.npz`` (no pickles)."""
    c = np.asarray(centres, dtype=np.float32)
    check_shape(c, ("K", "D"), "centres")
    text = json.dumps(meta or {}, sort_keys=True, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    return write_npz(path, centres=c, meta_json=np.array(text))


def load_centres(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """Load ``(centres (K, D) float32, meta dict)`` written by :func:`save_centres`.

    Raises:
        OffroadError: missing file, not an npz of centres, or non-finite centres.
    """
    path = Path(path)
    if not path.is_file():
        raise fail("file not found", path)
    try:
        with np.load(path, allow_pickle=False) as data:
            c = np.asarray(data["centres"], dtype=np.float32)
            meta = json.loads(str(data["meta_json"])) if "meta_json" in data.files else {}
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise fail(f"not a centres file ({type(exc).__name__}: {exc})", path) from None
    if c.ndim != 2 or not np.all(np.isfinite(c)):
        raise fail(f"centres must be a finite (K, D) array, got shape {c.shape}", path)
    return c, meta
