"""Benchmark of BEV vote accumulation (:meth:`offroadlib.mapping.bev.SemanticMap.add_points`).

Target (issue 4): 5 million labelled points into a 200 x 200 grid in under 0.5 s on 2 CPU cores.
The points are drawn once (seeded, float32 world xy uniformly over the grid, labels uniform over
``n_labels``, 5 % of them -1 and 5 % outside the grid) and accumulated ``repeats`` times; the best
and median wall times are reported. The ``bench bev`` CLI calls :func:`bench_bev`.

Examples:
    >>> r = bench_bev(n_points=10_000, size=20, repeats=1)
    >>> r["accumulated_per_repeat"] + r["unlabelled"] + r["outside_grid"] == 10_000
    True
"""
from __future__ import annotations

import time

import numpy as np

from ..mapping.bev import BevGrid, SemanticMap

__all__ = ["bench_bev"]


def bench_bev(n_points: int = 5_000_000, size: int = 200, n_labels: int = 6, repeats: int = 3,
              cell: float = 0.2, seed: int = 0) -> dict:
    """Time accumulating ``n_points`` labelled points into a ``size x size`` grid.

    Returns:
        dict ``seconds`` (best of ``repeats``), ``median_seconds``, ``all_seconds``, ``points_per_second``,
        ``n_points``, ``size``, ``n_labels``, ``repeats``, ``accumulated_per_repeat``, ``unlabelled``,
        ``outside_grid``, ``target_seconds`` (0.5) and ``ok`` (best < target).
    """
    if n_points < 1 or size < 1 or n_labels < 1 or repeats < 1:
        raise ValueError("n_points, size, n_labels and repeats must be >= 1")
    rng = np.random.default_rng(seed)
    extent = size * cell
    grid = BevGrid((extent, extent), cell)
    xy = rng.uniform(-0.5 * extent, 0.5 * extent, (n_points, 2)).astype(np.float32)
    out = rng.random(n_points) < 0.05
    xy[out] += np.float32(2 * extent)
    labels = rng.integers(0, n_labels, n_points).astype(np.int64)
    labels[rng.random(n_points) < 0.05] = -1
    m = SemanticMap(grid, n_labels)
    times, c = [], {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        c = m.add_points(xy, labels)
        times.append(time.perf_counter() - t0)
    if int(m.counts.sum()) != repeats * c["accumulated"]:
        raise RuntimeError("vote total does not match the accumulated points")
    best = min(times)
    return {"seconds": best, "median_seconds": float(np.median(times)), "all_seconds": times,
            "points_per_second": n_points / best, "n_points": n_points, "size": size, "n_labels": n_labels,
            "repeats": repeats, "accumulated_per_repeat": c["accumulated"], "unlabelled": c["unlabelled"],
            "outside_grid": c["outside_grid"], "target_seconds": 0.5, "ok": best < 0.5}
