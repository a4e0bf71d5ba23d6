""""What this run shows, and what it does not": sentences computed from the run's numbers.

Each claim compares two measured values and says whether their intervals over seeds separate,
overlap (the difference is inside the spread), or could not be tested (one seed). Nothing here is a
fixed result: with other numbers, the sentences change.

Examples:
    >>> from offroadlib.study.readout import Val
    >>> compare("ours", Val(0.6, 0.55, 0.65, 3, "sd"), "hand-made", Val(0.3, 0.28, 0.32, 3, "sd"))
    'ours 0.600 vs hand-made 0.300 (+0.300; the intervals over 3 seeds separate)'
    >>> compare("ours", Val(0.6, 0.5, 0.7, 3, "sd"), "hand-made", Val(0.55, 0.5, 0.6, 3, "sd"))
    'ours 0.600 vs hand-made 0.550 (+0.050; inside the spread over seeds: not a separation)'
    >>> compare("ours", Val(0.6), "hand-made", Val(0.5))  # one seed: no spread to test against
    'ours 0.600 vs hand-made 0.500 (+0.100)'
"""
from __future__ import annotations

import html
from typing import Any, Mapping, Optional

from .readout import METHODS, Val, context, first, headline_rows, lookup, separated, value

__all__ = ["compare", "findings"]


def compare(a_name: str, a: Val, b_name: str, b: Val) -> str:
    """``a`` vs ``b`` with their difference and whether it stands out of the spread over seeds."""
    sep = separated(a, b)
    how = {True: f"the intervals over {min(a.n, b.n)} seeds separate" if a.kind != "ci" else "the 95% intervals separate",
           False: "inside the spread over seeds: not a separation" if a.kind != "ci" else
           "the 95% intervals overlap: not a separation",
           None: ""}[sep]
    return f"{a_name} {a.mean:.3f} vs {b_name} {b.mean:.3f} ({a.mean - b.mean:+.3f}{'; ' + how if how else ''})"


def _best_baseline(vals: Mapping[str, Optional[Val]]) -> Optional[tuple[str, Val]]:
    base = [(label, vals[m]) for m, label in METHODS[1:] if vals.get(m) is not None]
    return max(base, key=lambda x: x[1].mean) if base else None


def _table2(metrics: Mapping[str, Any]) -> list[str]:
    out = []
    mean = {r: value(first(metrics, [f"07_cross_scene.intervals.{r}.accuracy", f"07_cross_scene.mean_other_{r}"]))
            for r in ("base", "base_DA", "BG192", "BG256", "BG320", "random_init", "handcrafted")}
    mean = {r: v for r, v in mean.items() if v is not None}
    bg = [r for r in ("BG192", "BG256", "BG320") if r in mean]
    if "base_DA" in mean and bg:
        parts = [compare(r, mean[r], "base_DA", mean["base_DA"]) for r in bg]
        n_better = sum(mean[r].mean > mean["base_DA"].mean for r in bg)
        out.append(f"Background context across scenes (mean R on other subsets): {n_better} of {len(bg)} "
                   f"BG variants above base_DA; " + "; ".join(parts) + ". The paper has all three above.")
    trained = {r: v for r, v in mean.items() if r not in ("random_init", "handcrafted")}
    if trained:
        lo, hi = min(v.mean for v in trained.values()), max(v.mean for v in trained.values())
        out.append(f"Trained variants reach mean R {lo:.3f}-{hi:.3f} on other subsets (paper 0.851-0.898 on "
                   f"its data)" + (f"; the baselines {', '.join(f'{r} {mean[r].mean:.3f}' for r in ('random_init', 'handcrafted') if r in mean)}."
                                   if "random_init" in mean or "handcrafted" in mean else "."))
    return out


def _real(metrics: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    m = metrics.get("08_real_data") or {}
    if not m.get("available"):
        return [], ["Anything about real frames: none were available to this run."]
    from .readout import REAL_MODELS, REAL_SETS, real_scores

    shows, not_shows = [], []
    scores, labels = real_scores(m), dict(REAL_MODELS)
    trained = [mo for mo in scores if mo.endswith("_trained") and not mo.startswith("synthetic")]
    for s in dict.fromkeys(s for d in scores.values() for s in d):
        label = REAL_SETS.get(s, s.replace("_", " "))
        base = {k: value(scores.get(k, {}).get(s, {}).get("miou")) for k in ("random_init", "handcrafted")}
        best = _best_baseline(base)
        for mo in trained:
            ours = value(scores[mo].get(s, {}).get("miou"))
            if ours is not None and best is not None:
                shows.append(f"Real frames, {label}, pixel mIoU: " + compare(labels.get(mo, mo), ours, best[0], best[1]) + ".")
        n = next((value(d[s].get("n_frames")) for d in scores.values() if s in d and d[s].get("n_frames") is not None), None)
        if n is not None and n.mean <= 3:
            not_shows.append(f"How well the models do on {label} in general: scored on {n.mean:.0f} "
                             f"frame{'s' if n.mean != 1 else ''}.")
    return shows, not_shows


def findings(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """``(shows, does_not_show)``: HTML-safe sentences computed from ``metrics`` and the run's config."""
    rows = headline_rows(metrics, config)
    ctx, p = context(metrics, config), config.get("parameters") or {}
    shows: list[str] = []
    for r in rows:  # ours vs the best baseline; same-drive rows left out (near-duplicates of training frames)
        if r.on.endswith("(same drive)") and any(x.on.endswith("(new drive)") for x in rows):
            continue
        ours, best = r.values.get("ours"), _best_baseline(r.values)
        if ours is not None and best is not None:
            shows.append(f"{r.metric[0].upper()}{r.metric[1:]}, {r.on}: " + compare("ours", ours, best[0], best[1]) + ".")
    by = {(r.metric, r.on.split("(")[-1]): r for r in rows}
    same = by.get(("anchor accuracy R", "same drive)"))
    for key, label in (("new drive)", "a new drive"), ("cross-scene)", "the other subsets")):
        other = by.get(("anchor accuracy R", key))
        if same and other and same.values.get("ours") and other.values.get("ours"):
            shows.append(f"Anchor R of ours from the same drive to {label}: " +
                         compare("same drive", same.values["ours"], label, other.values["ours"]) + ".")
    flat, lidar = value(lookup(metrics, "06_mapping.map_accuracy_flat")), value(lookup(metrics, "06_mapping.map_accuracy_lidar"))
    if flat and lidar:
        shows.append("BEV map, cell accuracy: " + compare("LiDAR projection", lidar, "flat ground", flat) + ".")
    right, wrong = value(lookup(metrics, "06_mapping.conf_right_lidar")), value(lookup(metrics, "06_mapping.conf_wrong_lidar"))
    if right and wrong:
        shows.append("Map confidence, mean over cells: " + compare("right cells", right, "wrong cells", wrong) + ".")
    shows += _table2(metrics)
    real_shows, not_shows = _real(metrics)
    shows += real_shows
    if len(ctx["seeds"]) == 1:
        not_shows.insert(0, "How much any number varies with the seed: this run used one seed, so no "
                            "difference above is tested against seed spread.")
    if (config.get("data") or {}).get("subsets"):
        not_shows.append("Accuracy on the paper's drives: the scenes here are synthetic, where colour alone "
                         "separates classes far more than in real images.")
    steps = lookup(metrics, "07_cross_scene.steps_per_variant")
    if steps is not None:
        not_shows.append(f"Whether the paper's Table II digits reproduce: each variant here trained {steps} steps "
                         f"at {p.get('input_size', '?')} px input (paper: 224 px, full training).")
    if not rows:
        not_shows.append("Any headline result: the scoring notebooks did not finish.")
    return [html.escape(s) for s in shows], [html.escape(s) for s in not_shows]
