"""The report's front page, written from ``metrics.json`` like the results section of a paper.

The run's setting in one paragraph, the headline table (ours vs random-init vs hand-made, mean and
spread over seeds), the real-data table, Table II beside the paper's values, what the numbers do and
do not show (:mod:`.findings`), thumbnails of the key figures linking to their notebook, and the
notebooks' status. Every number names its unit and what it was measured on; a number the run did not
produce is "not measured", never a raw key dump.
"""
from __future__ import annotations

import html
from typing import Any, Mapping, Optional, Sequence

from .findings import findings
from .readout import METHODS, REAL_MODELS, REAL_SETS, Val, first, headline_rows, lookup, real_scores, value

__all__ = ["cell", "setting", "headline_table", "real_table", "table2", "front_page", "KEY_FIGURES"]

# (figure file stem, notebook it comes from, what it shows)
KEY_FIGURES = (("04_segmentations", "held-out frames segmented by each method, beside the truth"),
               ("07_table_accuracy", "Table II on our data: anchor R per train/test subset"),
               ("06_maps", "BEV maps of the drive and their confidence"),
               ("05_heights", "LiDAR height per cluster and per true class (Fig. 9)"),
               ("02_similarity", "similarity of one query anchor to the others (Fig. 6)"),
               ("08_real_segmentations", "real held-out RUGD frames segmented"))
esc = html.escape


def cell(v: Optional[Val], digits: int = 3) -> str:
    """A table cell's content on one line: the mean, then its spread in small type (nothing for one seed;
    the table's caption names the kind of spread and the number of seeds once)."""
    if v is None:
        return "<span class='na'>not measured</span>"
    if v.lo is None:
        sub = ""
    elif v.kind == "sd":
        sub = f"&plusmn;{(v.hi - v.lo) / 2:.{digits}f}"
    else:  # a 95% interval or a min-max range
        sub = f"[{v.lo:.{digits}f}, {v.hi:.{digits}f}]"
    return f"<span class='v'>{v.mean:.{digits}f}</span>" + (f" <span class='s'>{sub}</span>" if sub else "")


def _spread_note(vals: Sequence[Optional[Val]]) -> str:
    """The caption's word on spread: one seed (no spread) unless some value carries one."""
    vals = [v for v in vals if v is not None]
    if not vals or all(v.lo is None and v.n <= 1 for v in vals):
        return "One seed: no spread over seeds is measured, so small differences may be noise."
    ns = sorted({v.n for v in vals if v.lo is not None and v.kind != "ci"})
    seeds = f" over {' or '.join(str(n) for n in ns)} seeds" if ns else ""
    kinds = {v.kind for v in vals if v.lo is not None}
    words = {"sd": f"&plusmn; standard deviation{seeds}", "ci": "[95% bootstrap interval over seeds and frames]",
             "range": f"[min, max]{seeds}"}
    return "Small type: " + "; ".join(words[k] for k in sorted(kinds)) + "; a value without one is a single model."


def _hardware(prov: Mapping[str, Any]) -> str:
    hw = prov.get("hardware") or {}
    parts = [hw.get("cpu") or prov.get("platform", "unknown machine")]
    if hw.get("cores"):
        parts.append(f"{hw['cores']} cores")
    if hw.get("torch_threads"):
        parts.append(f"{hw['torch_threads']} torch threads")
    parts.append(f"GPU {hw['gpu']}" if hw.get("gpu") else "no GPU")
    return ", ".join(str(p) for p in parts)


def setting(profile: Mapping[str, Any], config: Mapping[str, Any], prov: Mapping[str, Any],
            state: Mapping[str, Any], timings: Mapping[str, Any], seeds: Sequence[Any]) -> str:
    """The run in one paragraph: profile, data and sizes, seeds, hardware, time, commit."""
    data, p = config.get("data") or {}, config.get("parameters") or {}
    subsets = data.get("subsets") or {}
    if subsets:
        tr, te = data.get("train_frames") or {}, data.get("test_frames") or {}
        ds = (f"synthetic drives {', '.join(f'{k} ({v} frames)' for k, v in subsets.items())} at "
              f"{data.get('width')} &times; {data.get('height')} px; training anchors on "
              f"{' / '.join(str(tr.get(k, '?')) for k in subsets)} frames, held-out anchors on "
              f"{' / '.join(str(te.get(k, '?')) for k in subsets)} frames (training drive: {next(iter(subsets))})")
    else:
        ds = "the manifests " + ", ".join(f"<code>{esc(str(m).rsplit('/', 2)[-2] if '/' in str(m) else str(m))}</code>"
                                          for m in p.get("manifests", [])) + " (the first one trains)"
    rec = dict(p)
    if p.get("recipe"):  # notebooks 02 and 08 trained a profile's recipe: its values, not the variant sizes
        from ..errors import OffroadError
        from ..method.recipe import recipe_from_profile

        try:
            rec = {**p, **recipe_from_profile(str(p["recipe"]), dict(p.get("recipe_overrides") or {})).to_dict()}
            rec["variant"] = f"recipe {p['recipe']} ({rec['arch']}, {rec['pretrain_steps']} pretraining steps)"
        except OffroadError:  # a report of an old run whose recipe is gone or changed still renders
            rec["variant"] = f"recipe {p['recipe']}"
    g = lambda *keys: esc(str(next((rec[k] for k in keys if rec.get(k) is not None), "?")))  # noqa: E731
    model = (f"main model {g('variant', 'arch')}: {g('input_size')} px encoder input, {g('n_neg', 'n_negatives')} "
             f"negatives, {g('batch_size')} queries a step, {g('steps')} steps; K = {g('K')}")
    secs = sum(float(s.get("seconds", 0) or 0) for s in state.values())
    total = timings.get("total_seconds")
    t = (f"{total / 60:.1f} min wall in all" if total else f"{secs / 60:.1f} min of notebook time")
    git = prov.get("git") or {}
    commit = (git.get("commit") or "unknown")[:10] + (" with uncommitted changes" if git.get("dirty") else "")
    nseed = (f"seed {seeds[0]} (one seed: no spread over seeds is measured)" if len(seeds) == 1
             else f"seeds {', '.join(str(s) for s in seeds)} (tables give mean and spread over them)")
    return (f"<p class='setting'><b>Setting.</b> Profile <b>{esc(str(profile.get('name', config.get('profile', '?'))))}</b>. "
            f"Data: {ds}. The {model}. {nseed.capitalize()}. "
            f"Hardware: {esc(_hardware(prov))}. Time: {t}. Code: commit <code>{esc(commit)}</code>.</p>")


def headline_table(metrics: Mapping[str, Any], config: Mapping[str, Any]) -> str:
    """Ours vs the two baselines on every headline metric, with unit and what it is measured on."""
    rows = headline_rows(metrics, config)
    if not rows:
        return "<p class='na'>No headline numbers in this run (notebooks 03-06 did not finish).</p>"
    head = "".join(f"<th>{esc(label)}</th>" for _, label in METHODS)
    body = "".join(f"<tr><th class='m'>{esc(r.metric)}<span class='s'>{esc(r.on)}</span></th>"
                   + "".join(f"<td>{cell(r.values[m])}</td>" for m, _ in METHODS) + "</tr>" for r in rows)
    note = _spread_note([v for r in rows for v in r.values.values()])
    units = "; ".join(f"{m.split()[-1] if m.startswith('anchor') else m}: {u}"
                      for m, u in dict((r.metric, r.unit) for r in rows).items())
    return (f"<table class='results'><thead><tr><th></th>{head}</tr></thead><tbody>{body}</tbody></table>"
            f"<p class='caption'>{esc(units)}. Ours: the trained encoder with K-means centres from the training "
            f"anchors; the baselines go through the same clustering and scoring. {note}</p>")


def real_table(metrics: Mapping[str, Any]) -> str:
    """Real frames: each model on each real evaluation set (R, ARI, mIoU), as notebook 08 recorded them."""
    m = metrics.get("08_real_data")
    if not m:
        return "<p class='na'>Notebook 08 (real frames) did not run.</p>"
    if not m.get("available", 1):
        return "<p class='na'>No real frames in this run: the sample folder (<code>real_data_dir</code>) was absent.</p>"
    scores = real_scores(m)
    sets = sorted(dict.fromkeys(s for d in scores.values() for s in d),
                  key=lambda s: list(REAL_SETS).index(s) if s in REAL_SETS else len(REAL_SETS))
    keys = (("accuracy", "R"), ("ari", "ARI"), ("miou", "mIoU"))
    head1 = "".join(f"<th colspan='{len(keys)}'>{esc(REAL_SETS.get(s, s.replace('_', ' ')))}</th>" for s in sets)
    head2 = "".join(f"<th>{k}</th>" for _ in sets for _, k in keys)
    body, allv = [], []
    labels = dict(REAL_MODELS)
    for mo in sorted(scores, key=lambda x: list(labels).index(x) if x in labels else len(labels)):
        vals = [value(scores[mo].get(s, {}).get(k)) for s in sets for k, _ in keys]
        allv += vals
        if any(vals):
            body.append(f"<tr><th class='m'>{esc(labels.get(mo, mo.replace('_', ' ')))}</th>"
                        + "".join(f"<td>{cell(v, 2)}</td>" for v in vals) + "</tr>")
    if not body:
        return "<p class='na'>Notebook 08 recorded no real-frame scores.</p>"
    n = {s: next((value(d[s].get("n_frames")) for d in scores.values() if s in d and d[s].get("n_frames") is not None),
                 None) for s in sets}
    note = "; ".join(f"{REAL_SETS.get(s, s)}: {n[s].mean:.0f} frame{'s' if n[s].mean != 1 else ''}" for s in sets if n[s])
    return (f"<table class='results'><thead><tr><th rowspan='2'></th>{head1}</tr><tr>{head2}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table><p class='caption'>Anchor R (Rand index of simulated anchor "
            f"pairs) and ARI on held-out anchors; pixel mIoU after Hungarian matching of clusters to class "
            f"groups; all 0-1. {esc(note)}. {_spread_note(allv)}</p>")


def _pm_std(d: Any, n: int) -> Optional[Val]:
    """A Table II cell: ``{"accuracy", "accuracy_std"}`` over ``n`` seeds as mean +- sd (or a plain value)."""
    v = value(lookup(d, "accuracy"))
    sd = lookup(d, "accuracy_std")
    if v is None or n < 2 or not isinstance(sd, (int, float)) or sd != sd:
        return v
    return Val(v.mean, v.mean - sd, v.mean + sd, n, "sd")


def table2(metrics: Mapping[str, Any]) -> str:
    """Table II (anchor R, train on X, test on Y) of this run, each cell with the paper's value under it."""
    from .cross_scene import PAPER_TABLE, columns

    res = lookup(metrics, "07_cross_scene.result") or {}
    scores, subsets = res.get("scores") or {}, res.get("subsets") or []
    if not scores:
        return "<p class='na'>Notebook 07 (cross-scene) did not run.</p>"
    cols = columns(subsets)
    paper_cols = columns(["A", "B", "C"]) if subsets == ["A", "B", "C"] else []
    head1 = "".join(f"<th colspan='{len(subsets)}'>trained on {esc(t)}</th>" for t in subsets)
    head2 = "".join(f"<th>{esc(e)}</th>" for _, e in cols)
    body, allv = [], []
    seeds = lookup(metrics, "07_cross_scene.seeds")
    n_seeds = len(seeds) if isinstance(seeds, list) else 1
    order = [r for r in res.get("rows") or [] if r in scores] + [r for r in scores if r not in (res.get("rows") or [])]
    for row in order:
        sc, cells = scores[row], []
        for t, e in cols:
            v = _pm_std(lookup(sc, f"{t}->{e}"), n_seeds)
            allv.append(v)
            ref = PAPER_TABLE.get(row, {}).get(t) if paper_cols else None
            pv = ref[([t] + [s for s in subsets if s != t]).index(e)] if ref else None
            cells.append(f"<td>{cell(v, 3) if v else cell(None)}"
                         + (f"<span class='p'>paper {pv:.3f}</span>" if pv is not None else "") + "</td>")
        off = [value(lookup(sc, f"{t}->{e}.accuracy")) for t, e in cols if t != e]
        off = [v.mean for v in off if v]
        mean = first(metrics, [f"07_cross_scene.intervals.{row}.accuracy", f"07_cross_scene.mean_other_{row}"])
        mean = value(mean) or (Val(sum(off) / len(off)) if off else None)
        allv.append(mean)
        pm = PAPER_TABLE.get(row, {}).get("mean") if paper_cols else None
        cells.append(f"<td class='mean'>{cell(mean, 3)}" + (f"<span class='p'>paper {pm:.3f}</span>" if pm else "") + "</td>")
        body.append(f"<tr><th class='m'>{esc(row)}</th>{''.join(cells)}</tr>")
    steps = lookup(metrics, "07_cross_scene.steps_per_variant")
    return (f"<table class='results t2'><thead><tr><th rowspan='2'>variant</th>{head1}<th rowspan='2'>mean on "
            f"other subsets</th></tr><tr>{head2}</tr></thead><tbody>{''.join(body)}</tbody></table>"
            f"<p class='caption'>Anchor accuracy R (Rand index of anchor pairs, 0-1) on held-out frames of the "
            f"test subset; the last column averages the other-subset cells (with a bootstrap interval over seeds "
            f"and frames where the run has one). Under each cell the paper's Table II value (their data, 224 px "
            f"input, full training). "
            f"Here each variant trained {steps if steps is not None else '?'} steps; compare the pattern, "
            f"not the digits. {_spread_note(allv)}</p>")


def _figures(thumbs: Mapping[str, str], rendered: set[str]) -> str:
    items = [f"<a class='thumb' href='#nb-{esc(stem[:2]) if stem[:2] in rendered else 'figures'}'><img loading='lazy' alt='{esc(what)}' src='{thumbs[stem]}'/>"
             f"<span>{esc(what)} <i>(notebook {esc(stem[:2])})</i></span></a>"
             for stem, what in KEY_FIGURES if stem in thumbs]
    return "<div class='thumbs'>" + "".join(items) + "</div>" if items else "<p class='na'>No figures.</p>"


def _status(names: Sequence[str], state: Mapping[str, Any], rendered: set[str]) -> str:
    link = lambda n: f"<a href='#nb-{esc(n[:2])}'>{esc(n)}</a>" if n[:2] in rendered else esc(n)  # noqa: E731
    rows = "".join(f"<tr><td>{link(n)}</td><td class='st-{esc(str(s.get('status', 'not run')))}'>"
                   f"{esc(str(s.get('status', 'not run')))}</td><td>{float(s.get('seconds', 0) or 0):.0f} s</td>"
                   f"<td>{esc(str(s.get('error', '')))}</td></tr>" for n in names for s in [state.get(n, {})])
    return f"<table class='status'><tr><th>notebook</th><th>status</th><th>time</th><th>error</th></tr>{rows}</table>"


def front_page(profile: Mapping[str, Any], config: Mapping[str, Any], metrics: Mapping[str, Any],
               prov: Mapping[str, Any], state: Mapping[str, Any], timings: Mapping[str, Any],
               names: Sequence[str], thumbs: Mapping[str, str], rendered: Sequence[str] = ()) -> str:
    """HTML of the front page (``thumbs``: figure stem -> image URL, for the key figures present;
    ``rendered``: the notebooks whose section follows on the page, which links may point to)."""
    from .readout import context

    seeds = context(metrics, config)["seeds"]
    done = {n[:2] for n in rendered}
    shows, not_shows = findings(metrics, config)
    li = lambda xs: "".join(f"<li>{x}</li>" for x in xs)  # noqa: E731 - findings are already escaped HTML
    return (f"<section id='results' class='front'>"
            f"{setting(profile, config, prov, state, timings, seeds)}"
            f"<div class='grid'><div><h2 id='headline'>Headline results</h2>{headline_table(metrics, config)}</div>"
            f"<div><h2 id='real'>Real frames</h2>{real_table(metrics)}</div></div>"
            f"<h2 id='findings'>What this run shows, and what it does not</h2><div class='grid'>"
            f"<div><h3>Shows</h3><ul>{li(shows)}</ul></div><div><h3>Does not show</h3><ul>{li(not_shows)}</ul></div></div>"
            f"<h2 id='table2'>Cross-scene validation (paper Table II)</h2>{table2(metrics)}"
            f"<h2 id='figures'>Key figures</h2>{_figures(thumbs, done)}"
            f"<h2 id='status'>Notebooks</h2>{_status(names, state, done)}</section>")
