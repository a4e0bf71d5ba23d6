"""Reading ``metrics.json`` for the report: values with their spread, and the headline rows.

Tolerant by design: every number is looked up along a list of candidate paths (the layout of
``metrics.json`` changes as notebooks grow), a missing one is ``None`` and shown as "not measured",
and a value may be a plain number (one seed) or a summary over seeds
``{"mean", "std" | "min"/"max" | "lo"/"hi" (a bootstrap interval) | "values", "n"}``.

Examples:
    >>> m = {"03_clustering": {"anchor_accuracy_test": 0.9, "scores": {"A": {"ari": 0.7}}},
    ...      "08_real_data": {"rugd_trained.rugd_test.miou": 0.2}}
    >>> lookup(m, "03_clustering.scores.A.ari"), lookup(m, "08_real_data.rugd_trained.rugd_test.miou")
    (0.7, 0.2)
    >>> v = value({"mean": 0.9, "values": [0.88, 0.9, 0.92]})
    >>> round(v.mean, 3), v.n, v.kind, round(v.lo, 3), round(v.hi, 3)
    (0.9, 3, 'sd', 0.88, 0.92)
    >>> value(0.5).n, value("x"), value(float("nan"))
    (1, None, None)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Sequence

__all__ = ["Val", "lookup", "first", "value", "separated", "Row", "headline_rows", "context", "METHODS", "REAL_MODELS", "REAL_SETS", "real_scores"]

METHODS = (("ours", "ours"), ("random_init", "random-init encoder"), ("handcrafted", "hand-made Lab + LBP"))


def lookup(d: Any, path: str) -> Any:
    """``d`` along a dotted ``path``; keys that themselves contain dots are matched too. None if absent."""
    if path == "":
        return d
    if not isinstance(d, Mapping):
        return None
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        key = ".".join(parts[:i])
        if key in d:
            got = lookup(d[key], ".".join(parts[i:]))
            if got is not None:
                return got
    return None


def first(d: Any, paths: Sequence[str]) -> Any:
    """The first of ``paths`` present in ``d`` (None when none is)."""
    for p in paths:
        v = lookup(d, p)
        if v is not None:
            return v
    return None


@dataclass(frozen=True)
class Val:
    """A measured value: ``mean``, an interval ``[lo, hi]`` (None for one seed), ``n`` seeds or draws, and
    ``kind`` of the interval: ``"sd"`` (mean +- standard deviation), ``"range"`` (min..max), ``"ci"``."""

    mean: float
    lo: Optional[float] = None
    hi: Optional[float] = None
    n: int = 1
    kind: str = ""


def _num(x: Any) -> Optional[float]:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if math.isfinite(x) else None


def value(v: Any) -> Optional[Val]:
    """A number or a summary dict as a :class:`Val`; None for anything else (NaN included)."""
    if _num(v) is not None:
        return Val(float(v))
    if not isinstance(v, Mapping):
        return None
    seq = next((v[k] for k in ("values", "per_seed", "seeds_values") if isinstance(v.get(k), (list, tuple))), None)
    xs = [x for x in (_num(s) for s in (seq or [])) if x is not None]
    mean = _num(v.get("mean", v.get("value")))
    if mean is None and xs:
        mean = sum(xs) / len(xs)
    if mean is None:
        return None
    n = int(v.get("n", v.get("n_seeds", len(xs) or 1)))
    ci = v.get("ci", v.get("ci95"))
    lo, hi = (ci if isinstance(ci, (list, tuple)) and len(ci) == 2 else
              (v.get("ci_low", v.get("lo")), v.get("ci_high", v.get("hi"))))
    if _num(lo) is not None and _num(hi) is not None:
        return Val(mean, float(lo), float(hi), n, "ci")
    sd = _num(v.get("std", v.get("sd")))
    if sd is None and len(xs) > 1:
        sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1))
    if sd is not None and n > 1:
        return Val(mean, mean - sd, mean + sd, n, "sd")
    if n > 1 and _num(v.get("min")) is not None and _num(v.get("max")) is not None:
        return Val(mean, float(v["min"]), float(v["max"]), n, "range")
    return Val(mean, None, None, n)


def separated(a: Val, b: Val) -> Optional[bool]:
    """True when ``a`` and ``b``'s intervals do not overlap, False when they do, None when one has none."""
    if a.lo is None or b.lo is None:
        return None
    return a.hi < b.lo or b.hi < a.lo


@dataclass
class Row:
    """One headline row: what (``metric``), on what (``on``), its unit, and a :class:`Val` per method."""

    metric: str
    on: str
    unit: str
    values: dict[str, Optional[Val]]


def context(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> dict[str, Any]:
    """Names the rows' texts use: training subset, other subsets, frame counts, seeds."""
    data = config.get("data") or {}
    subsets = [k for k in (lookup(metrics, "01_annotations.subsets") or lookup(metrics, "03_clustering.subsets")
                           or data.get("subsets") or {}) if k != "train"]
    train = subsets[0] if subsets else "the training drive"
    tests = data.get("test_frames") or {}
    params = config.get("parameters") or {}
    seeds = params.get("seeds") or lookup(metrics, "03_clustering.seeds") or [params.get("seed", 0)]
    return {"train": train, "others": ", ".join(subsets[1:]) or "none", "n_test": tests.get(train, "?"),
            "n_test_other": sum(int(v) for k, v in tests.items() if k != train) if tests else "?",
            "n_seg": lookup(metrics, "04_segmentation.n_frames") or params.get("n_seg_frames", "?"),
            "seg_drive": str(lookup(metrics, "04_segmentation.frames_drive") or "held out").replace("_", " "),
            "map_drive": (lambda d: d if "drive" in d else f"drive {d}")(
                str(lookup(metrics, "06_mapping.drive") or train).replace("_", " ")),
            "seeds": seeds if isinstance(seeds, list) else [seeds]}


def _other(base: str, drive: str, metric: str, old: str = "") -> Callable[[Mapping[str, Any], dict], Any]:
    """Mean over the other subsets of ``<base>.<subset>.<drive>.<metric>``, per seed when the values are
    there (so the spread survives); else the old layout's ``old`` key."""
    def get(m: Mapping[str, Any], ctx: dict) -> Any:
        subs = lookup(m, base) or {}
        got = [lookup(d, f"{drive}.{metric}") for k, d in subs.items() if k not in ("train", ctx["train"])]
        got = [g for g in got if value(g) is not None]
        if not got:
            return lookup(m, old) if old else None
        per_seed = [g.get("values") if isinstance(g, Mapping) else None for g in got]
        if all(isinstance(p, list) and len(p) == len(per_seed[0]) for p in per_seed) and len(per_seed[0]) > 1:
            return {"values": [sum(x) / len(x) for x in zip(*per_seed)]}
        return sum(value(g).mean for g in got) / len(got)
    return get


def _old(path: str) -> Callable[[Mapping[str, Any], dict], Any]:
    """A key of the one-seed layout, read only where the per-seed layout (``03_clustering.subsets``) is absent:
    there ``anchor_accuracy_test`` meant the training drive's held-out frames, since then a new drive's."""
    return lambda m, ctx: None if lookup(m, "03_clustering.subsets") else lookup(m, path.format(**ctx))


def _old_other(m: Mapping[str, Any], ctx: dict) -> Any:
    """The one-seed layout: ``03_clustering.scores.<subset>.ari`` averaged over the other subsets."""
    scores = lookup(m, "03_clustering.scores") or {}
    xs = [value(lookup(s, "ari")) for k, s in scores.items() if k not in ("train", ctx["train"])]
    xs = [x.mean for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


R_UNIT, ARI_UNIT = "Rand index of anchor pairs, 0-1", "adjusted Rand index, 0 = chance, 1 = perfect"
MIOU_UNIT = "mean IoU of pixels after Hungarian matching of clusters to classes, 0-1"
MAP_UNIT = "fraction of voted 0.5 m BEV cells whose label matches the true class map"
SAME = "held-out frames of the training drive {train} (same drive)"
NEW = "test drive through another {train} world (new drive)"
OTHER = "held-out frames of subsets {others} (cross-scene)"


def _anchor_rows(name: str, key: str, unit: str, old_same: list, old_other: list) -> tuple:
    """Same drive, new drive and cross-scene rows of one anchor score (``key``: accuracy or ari)."""
    sub, rnd, hand = "03_clustering.subsets.{train}", "03_clustering.random_init.{train}", "03_clustering.handcrafted.{train}"
    return ((name, SAME, unit, {"ours": [f"{sub}.same_drive.{key}", *old_same], "random_init": [f"{rnd}.same_drive.{key}"],
                                "handcrafted": [f"{hand}.same_drive.{key}"]}),
            (name, NEW, unit, {"ours": [f"{sub}.new_drive.{key}"], "random_init": [f"{rnd}.new_drive.{key}"],
                               "handcrafted": [f"{hand}.new_drive.{key}"]}),
            (name, OTHER, unit, {"ours": [_other("03_clustering.subsets", "new_drive", key), *old_other],
                                 "random_init": [_other("03_clustering.random_init", "new_drive", key)],
                                 "handcrafted": [_other("03_clustering.handcrafted", "new_drive", key)]}))


# (metric, measured on, unit, {method: candidate paths or functions}); "{train}" etc. filled by context()
HEADLINE: tuple[tuple[str, str, str, dict[str, Any]], ...] = (
    *_anchor_rows("anchor accuracy R", "accuracy", R_UNIT, [_old("03_clustering.anchor_accuracy_test")],
                  [_old("03_clustering.anchor_accuracy_other")]),
    *_anchor_rows("anchor ARI", "ari", ARI_UNIT, [_old("03_clustering.scores.{train}.ari")], [_old_other]),
    ("pixel mIoU", "first seed, beside the baselines: {n_seg} test frames of {train} ({seg_drive}), same K, window, stride", MIOU_UNIT,
     {m: [f"04_segmentation.methods.{m}.miou", f"04_segmentation.miou_{m}"] for m, _ in METHODS}
     | {"ours": ["04_segmentation.methods.ours.miou", "04_segmentation.miou"]}),
    ("pixel mIoU", SAME, MIOU_UNIT, {"ours": ["04_segmentation.subsets.{train}.same_drive.miou"]}),
    ("pixel mIoU", NEW, MIOU_UNIT, {"ours": ["04_segmentation.subsets.{train}.new_drive.miou"]}),
    ("BEV map accuracy", "{map_drive}, projected through LiDAR", MAP_UNIT,
     {"ours": ["06_mapping.over_seeds.lidar.accuracy", "06_mapping.map_accuracy_lidar"]}),
    ("BEV map accuracy", "{map_drive}, flat-ground projection", MAP_UNIT,
     {"ours": ["06_mapping.over_seeds.flat.accuracy", "06_mapping.map_accuracy_flat"]}),
)


def headline_rows(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> list[Row]:
    """The headline table's rows that have at least one measured value."""
    ctx = context(metrics, config)
    rows = []
    for metric, on, unit, cands in HEADLINE:
        vals = {}
        for method, _ in METHODS:
            got = None
            for c in cands.get(method, []):
                got = c(metrics, ctx) if callable(c) else lookup(metrics, c.format(**ctx))
                if value(got) is not None:
                    break
            vals[method] = value(got)
        if any(v is not None for v in vals.values()):
            rows.append(Row(metric, on.format(**ctx), unit, vals))
    return rows


# --- notebook 08's real-data scores (front page table and findings) -------------------------
REAL_MODELS = (("rugd_trained", "trained on RUGD"), ("ycor_trained", "trained on YCOR"),
               ("synthetic_trained", "trained on synthetic A"), ("random_init", "random-init encoder"),
               ("handcrafted", "hand-made Lab + LBP"))
REAL_SETS = {"rugd_test": "RUGD, held-out sequences", "rellis": "RELLIS-3D", "ycor_test": "YCOR, held-out groups"}


def real_scores(m: Mapping[str, Any]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{model: {set: {metric: value}}}`` from notebook 08's ``"<model>.<set>.<metric>"`` keys or nested dicts.

    Examples:
        >>> real_scores({"available": 1, "a.rugd_test.miou": 0.2, "scores": {"b": {"rellis": {"miou": 0.1}}}})
        {'a': {'rugd_test': {'miou': 0.2}}, 'b': {'rellis': {'miou': 0.1}}}
    """
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for k, v in m.items():
        parts = k.split(".")
        if len(parts) == 3:
            out.setdefault(parts[0], {}).setdefault(parts[1], {})[parts[2]] = v
        elif isinstance(v, Mapping) and k in ("scores", "models"):
            for mo, d in v.items():
                for s, r in (d.items() if isinstance(d, Mapping) else []):
                    if isinstance(r, Mapping):
                        out.setdefault(mo, {}).setdefault(s, {}).update(r)
    return out
