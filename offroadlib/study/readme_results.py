"""The README's results tables, written from a run folder's ``metrics.json`` (Markdown).

``python -m offroadlib.study.readme_results RUN`` prints them: the run's setting, the headline table
(ours vs random-init vs hand-made, mean +- sd over seeds; same drive vs new drive), Table II's
"mean on other subsets" column with its bootstrap intervals and the orderings they support, and the
real-data table. The README's section is this output pasted as it is, so every figure in it can be
traced to one run (and checked by rerunning this on that run).

Examples:
    >>> md_cell(Val(0.9, 0.88, 0.92, 3, "sd")), md_cell(Val(0.5)), md_cell(None)
    ('0.900 ± 0.020', '0.500', 'not measured')
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Optional

from ..io import read_json, read_yaml
from .rundir import RunDir
from .readout import METHODS, REAL_MODELS, REAL_SETS, Val, headline_rows, lookup, real_scores, value

__all__ = ["md_cell", "headline_markdown", "table2_markdown", "real_markdown", "recipe_markdown", "results_markdown",
           "main"]


def md_cell(v: Optional[Val], digits: int = 3) -> str:
    """A value as ``mean ± sd`` (seeds), ``mean [lo, hi]`` (interval or range), or the mean alone."""
    if v is None:
        return "not measured"
    if v.lo is None:
        return f"{v.mean:.{digits}f}"
    if v.kind == "sd":
        return f"{v.mean:.{digits}f} ± {(v.hi - v.lo) / 2:.{digits}f}"
    return f"{v.mean:.{digits}f} [{v.lo:.{digits}f}, {v.hi:.{digits}f}]"


def headline_markdown(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> str:
    rows = headline_rows(metrics, config)
    out = ["| metric | measured on | " + " | ".join(label for _, label in METHODS) + " |",
           "|---|---|" + "---|" * len(METHODS)]
    for r in rows:
        out.append(f"| {r.metric} | {r.on} | " + " | ".join(md_cell(r.values[m]) for m, _ in METHODS) + " |")
    return "\n".join(out)


def table2_markdown(metrics: Mapping[str, Any]) -> str:
    """Per cross-scene variant: mean anchor R and ARI on the other subsets' new drives, with intervals."""
    from .cross_scene import PAPER_TABLE

    iv = lookup(metrics, "07_cross_scene.intervals") or {}
    if not iv:
        return "(notebook 07 recorded no intervals)"
    out = ["| variant | mean R on other subsets [95 % interval] | mean ARI [95 % interval] | paper mean R |",
           "|---|---|---|---|"]
    for row, d in iv.items():
        pm = PAPER_TABLE.get(row, {}).get("mean")
        out.append(f"| {row} | {md_cell(value(lookup(d, 'accuracy')))} | {md_cell(value(lookup(d, 'ari')))} | "
                   f"{f'{pm:.3f}' if pm else '-'} |")
    rank = lookup(metrics, "07_cross_scene.ranking")
    if isinstance(rank, str) and rank.strip():
        out += ["", rank.strip()]
    return "\n".join(out)


def real_markdown(metrics: Mapping[str, Any]) -> str:
    m = metrics.get("08_real_data") or {}
    if not m or not m.get("available", 1):
        return "(no real frames in this run)"
    scores = real_scores(m)
    sets = [s for s in REAL_SETS if any(s in d for d in scores.values())]
    sets += sorted({s for d in scores.values() for s in d} - set(sets))
    out = ["| model | " + " | ".join(f"{REAL_SETS.get(s, s)} R / ARI / mIoU" for s in sets) + " |",
           "|---|" + "---|" * len(sets)]
    labels = dict(REAL_MODELS)
    for mo in sorted(scores, key=lambda x: list(labels).index(x) if x in labels else len(labels)):
        cells = []
        for s in sets:
            r = scores[mo].get(s, {})
            cells.append(" / ".join(md_cell(value(r.get(k)), 3) for k in ("accuracy", "ari", "miou")))
        out.append(f"| {labels.get(mo, mo)} | " + " | ".join(cells) + " |")
    n = {s: next((r[s].get("n_frames") for r in scores.values() if s in r and r[s].get("n_frames")), None) for s in sets}
    out += ["", "Frames scored: " + ", ".join(f"{REAL_SETS.get(s, s)} {int(v)}" for s, v in n.items() if v) + "."]
    return "\n".join(out)


def _sd(summary: Optional[Mapping[str, Any]]) -> str:
    """``mean ± sd`` of a seed summary (:func:`offroadlib.evaluation.intervals.seed_summary`)."""
    if not summary or summary.get("mean") is None:
        return "not measured"
    sd = summary.get("std")
    return f"{summary['mean']:.3f}" + (f" ± {sd:.3f}" if sd is not None and sd == sd else "")


def recipe_markdown(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> str:
    """The real profile's tables: per dataset and split, the recipe (mean ± sd over seeds) against the
    same seeds with ``recipe_ablation`` and the two baselines (one value each: they are not trained),
    then the pixel scores of notebook 04 with and without superpixels."""
    c = metrics.get("03_clustering") or {}
    subsets, base, hand = c.get("subsets") or {}, c.get("random_init") or {}, c.get("handcrafted") or {}
    ab = c.get("ablation") or {}
    changed = ", ".join(f"{k}={v}" for k, v in (ab.get("overrides") or {}).items())
    out = ["| data, split | recipe R | recipe ARI | " + (f"with {changed}: ARI | " if ab else "")
           + "random-init ARI | hand-made ARI | frames |", "|---|---|---|" + ("---|" if ab else "") + "---|---|---|"]
    for n, sets in subsets.items():
        for es in ("val", "new_drive"):
            if es not in sets:
                continue
            name = {"val": "validation", "new_drive": "test"}[es]
            abv = (ab.get("subsets") or {}).get(n, {}).get(es, {}).get("ari")
            nf = (sets[es].get("n_frames") or {}).get("mean")
            out.append(f"| {n}, {name} | {_sd(sets[es].get('accuracy'))} | {_sd(sets[es].get('ari'))} | "
                       + (f"{_sd(abv)} | " if ab else "")
                       + f"{md_cell(value(base.get(n, {}).get(es, {}).get('ari')))} | "
                       f"{md_cell(value(hand.get(n, {}).get(es, {}).get('ari')))} | {int(nf) if nf else '-'} |")
    seg = metrics.get("04_segmentation") or {}
    if seg.get("methods"):
        sp = seg.get("superpixels")
        out += ["", f"Pixel scores on {seg.get('n_frames')} test frames of the first dataset (notebook 04, seed "
                f"{(config.get('parameters') or {}).get('seed')}; Hungarian matching of clusters to grouped classes):", "",
                "| method | mIoU | pixel accuracy |" + (f" mIoU + {sp} | pixel accuracy + {sp} |" if sp else ""),
                "|---|---|---|" + ("---|---|" if sp else "")]
        for mo, r in seg["methods"].items():
            row = f"| {mo} | {r['miou']:.3f} | {r['pixel_accuracy']:.3f} |"
            if sp:
                q = (seg.get("superpixel_methods") or {}).get(mo, {})
                row += f" {q.get('miou', float('nan')):.3f} | {q.get('pixel_accuracy', float('nan')):.3f} |"
            out.append(row)
    return "\n".join(out)


def results_markdown(run: str | Path) -> str:
    run = RunDir(run)
    metrics = read_json(run.metrics)
    config = read_yaml(run.config) or {}
    prov = read_json(run.provenance) if run.provenance.is_file() else {}
    secs = sum(float(v.get("seconds", 0)) for v in run.read_state().values() if isinstance(v, dict))
    p = config.get("parameters") or {}
    head = (f"Run `{run.root.name}`: profile `{config.get('profile', config.get('name', '?'))}`, commit "
            f"`{str((prov.get('git') or {}).get('commit', '?'))[:7]}`, seeds {p.get('seeds', [p.get('seed')])} "
            f"(cross-scene {p.get('cross_seeds', '?')}), notebooks {secs / 60:.1f} min.")
    if str(p.get("recipe") or ""):  # the real profile: its own tables first
        return "\n\n".join([head, "**Anchor scores** (K-means on the training anchors; mean ± sd over seeds):",
                              recipe_markdown(metrics, config),
                              "**Cross-scene variants** (notebook 07; bootstrap over frames and seeds):",
                              table2_markdown(metrics), "**Real frames** (notebook 08):", real_markdown(metrics)])
    return "\n\n".join([head, "**Headline** (mean ± sd over training seeds):", headline_markdown(metrics, config),
                        "**Table II, mean on the other subsets' new drives** (bootstrap over frames and seeds):",
                        table2_markdown(metrics), "**Real frames** (notebook 08):", real_markdown(metrics)])


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m offroadlib.study.readme_results", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run folder with metrics.json and config.yaml")
    a = ap.parse_args(argv)
    if not RunDir(a.run).metrics.is_file():
        print(f"error: {a.run}: no metrics.json (run the study first)", file=sys.stderr)
        return 1
    print(results_markdown(a.run))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
