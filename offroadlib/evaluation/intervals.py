"""Spread over training seeds and bootstrap intervals over frames and seeds.

Every headline number of the study is a mean over several training seeds; :func:`seed_summary` gives
its mean, standard deviation (over seeds, ``ddof=1``), range and values. A ranking needs more than
two means: :func:`bootstrap_mean` resamples seeds and, within each drawn seed, frames (a two-level
bootstrap) and returns a percentile interval of the mean; :func:`separated` says whether two
intervals do not overlap, the only case where the study claims an order.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["seed_summary", "bootstrap_mean", "separated", "ranking"]


def seed_summary(values: Sequence[float]) -> dict[str, Any]:
    """``{"mean", "std", "min", "max", "n", "values"}`` of one number over seeds (NaN entries skipped).

    Examples:
        >>> s = seed_summary([0.9, 0.8, 1.0])
        >>> round(s["mean"], 3), round(s["std"], 3), s["n"]
        (0.9, 0.1, 3)
    """
    v = np.asarray([float(x) for x in values], float)
    ok = v[np.isfinite(v)]
    nan = math.nan
    return {"mean": float(ok.mean()) if ok.size else nan, "std": float(ok.std(ddof=1)) if ok.size > 1 else nan,
            "min": float(ok.min()) if ok.size else nan, "max": float(ok.max()) if ok.size else nan,
            "n": int(ok.size), "values": [float(x) for x in v]}


def bootstrap_mean(per_seed: Sequence[Sequence[float]], n_boot: int = 2000, level: float = 0.95,
                   seed: int = 0) -> dict[str, float]:
    """Percentile interval of the grand mean of ``per_seed`` (one list of per-frame scores per seed).

    Each replicate draws seeds with replacement, then frames with replacement within each drawn seed,
    and averages the per-seed means. Returns ``{"mean", "lo", "hi"}`` (NaN without data; a single seed
    resamples frames only).

    Examples:
        >>> r = bootstrap_mean([[0.9, 0.92, 0.88], [0.91, 0.9, 0.93]], n_boot=500)
        >>> r["lo"] <= r["mean"] <= r["hi"], round(r["mean"], 3)
        (True, 0.907)
    """
    groups = [np.asarray([x for x in g if np.isfinite(x)], float) for g in per_seed]
    groups = [g for g in groups if g.size]
    if not groups:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan}
    rng = np.random.default_rng(seed)
    s = len(groups)
    sizes = np.array([g.size for g in groups])
    flat = np.concatenate(groups)
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    pick_s = rng.integers(0, s, (n_boot, s))                                # (B, S) seeds drawn
    n_max = int(sizes.max())
    u = rng.random((n_boot, s, n_max))                                     # frames drawn, per seed
    idx = start[pick_s][..., None] + (u * sizes[pick_s][..., None]).astype(int)
    valid = np.arange(n_max)[None, None, :] < sizes[pick_s][..., None]
    means = np.where(valid, flat[idx], 0.0).sum(-1) / sizes[pick_s]        # (B, S) per-seed means
    boot = means.mean(1)
    a = (1 - level) / 2
    return {"mean": float(np.mean([g.mean() for g in groups])), "lo": float(np.quantile(boot, a)),
            "hi": float(np.quantile(boot, 1 - a))}


def separated(a: dict[str, float], b: dict[str, float]) -> bool:
    """True when the intervals ``a`` and ``b`` (``lo``, ``hi``) do not overlap.

    Examples:
        >>> separated({"lo": 0.1, "hi": 0.2}, {"lo": 0.25, "hi": 0.3}), separated({"lo": 0.1, "hi": 0.3}, {"lo": 0.25, "hi": 0.4})
        (True, False)
    """
    return bool(a["hi"] < b["lo"] or b["hi"] < a["lo"])


def ranking(intervals: dict[str, dict[str, float]]) -> list[str]:
    """Orderings the intervals support: ``"X > Y"`` for every pair whose intervals separate, best first.

    Examples:
        >>> ranking({"a": {"mean": .9, "lo": .88, "hi": .92}, "b": {"mean": .8, "lo": .7, "hi": .87},
        ...          "c": {"mean": .85, "lo": .8, "hi": .9}})
        ['a > b']
    """
    names = sorted(intervals, key=lambda k: -intervals[k]["mean"])
    return [f"{x} > {y}" for i, x in enumerate(names) for y in names[i + 1:]
            if separated(intervals[x], intervals[y]) and intervals[x]["mean"] > intervals[y]["mean"]]
