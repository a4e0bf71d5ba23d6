"""``report.html``: a front page of key numbers and figures, then every executed notebook in order.

Notebooks are rendered with nbconvert's ``HTMLExporter`` (code cells hidden, outputs and markdown
kept); the first notebook's ``<head>`` (styles) serves the whole page.
"""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any, Optional

from ..io import read_json, write_text
from .rundir import RunDir

__all__ = ["flatten_scalars", "front_page", "build_report"]


def flatten_scalars(metrics: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """Numbers of a nested metrics dict, keyed by dotted path (lists and strings left out).

    Examples:
        >>> flatten_scalars({"a": 1, "b": {"c": 0.5, "d": "x"}, "e": [1]})
        {'a': 1, 'b.c': 0.5}
    """
    out: dict[str, float] = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_scalars(v, key + "."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[key] = v
    return out


def _fmt(v: float) -> str:
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        return str(v)
    return f"{v:.4f}" if abs(v) < 1000 else f"{v:.1f}"


def front_page(run: RunDir, names: list[str], profile: dict[str, Any], timings: dict[str, float]) -> str:
    """HTML of the front page: run facts, per-notebook status and time, key numbers, key figures."""
    state = run.read_state()
    prov = read_json(run.provenance) if run.provenance.is_file() else {}
    metrics = read_json(run.metrics) if run.metrics.is_file() else {}
    git = prov.get("git", {})
    rows = []
    for n in names:
        s = state.get(n, {})
        err = html.escape(s.get("error", ""))
        rows.append(f"<tr><td>{n}</td><td>{s.get('status', 'not run')}</td>"
                    f"<td>{s.get('seconds', float('nan')):.1f}</td><td>{err}</td></tr>")
    parts = [
        f"<h1>offroadlib study: profile <code>{html.escape(str(profile.get('name')))}</code></h1>",
        f"<p>{html.escape(str(profile.get('description', '')))}</p>",
        "<p>git commit <code>{}</code>{}; data generation {:.0f} s; whole run {:.0f} s.</p>".format(
            git.get("commit"), " (work tree dirty)" if git.get("dirty") else "",
            timings.get("data_seconds", float("nan")), timings.get("total_seconds", float("nan"))),
        "<h2>Notebooks</h2><table><tr><th>notebook</th><th>status</th><th>seconds</th><th>error</th></tr>",
        *rows, "</table>", "<h2>Key numbers</h2>",
    ]
    for n in names:  # top-level numbers only (nested tables stay in metrics.json and the notebook)
        flat = {k: v for k, v in flatten_scalars(metrics.get(n, {})).items() if "." not in k}
        if not flat:
            continue
        cells = "".join(f"<tr><td>{html.escape(k)}</td><td>{_fmt(v)}</td></tr>" for k, v in flat.items())
        parts.append(f"<h3>{n}</h3><table>{cells}</table>")
    figs = sorted(run.figures.glob("*.png")) if run.figures.is_dir() else []
    if figs:
        parts.append("<h2>Key figures</h2>")
        for f in figs:
            data = base64.b64encode(f.read_bytes()).decode()
            parts.append(f"<figure><img style='max-width:100%' src='data:image/png;base64,{data}'/>"
                         f"<figcaption>{html.escape(f.stem)}</figcaption></figure>")
    return "<div class='front-page' style='padding:1em 2em'>" + "\n".join(parts) + "</div>"


def build_report(run: RunDir, names: list[str], profile: dict[str, Any],
                 timings: Optional[dict[str, float]] = None) -> Path:
    """Write ``<run>/report.html`` from the executed notebooks present in the run folder."""
    import nbformat
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(exclude_input=True, exclude_input_prompt=True, exclude_output_prompt=True)
    head, bodies = "<head><meta charset='utf-8'><title>offroadlib study</title></head>", []
    for n in names:
        path = run.notebook(n)
        if not path.is_file():
            continue
        body, _ = exporter.from_notebook_node(nbformat.read(path, as_version=4))
        if not bodies:
            start, end = body.find("<head>"), body.find("</head>")
            if start >= 0 and end > start:
                head = body[start:end + len("</head>")].replace("<title>Notebook</title>",
                                                                "<title>offroadlib study</title>")
        b0, b1 = body.find("<body"), body.rfind("</body>")
        inner = body[body.find(">", b0) + 1:b1] if b0 >= 0 and b1 > b0 else body
        bodies.append(f"<section id='{n}'><hr/><h1 style='padding:0 1em'>{n}</h1>{inner}</section>")
    front = front_page(run, names, profile, timings or {})
    page = f"<!DOCTYPE html>\n<html>{head}<body class='jp-Notebook'>{front}{''.join(bodies)}</body></html>\n"
    return write_text(run.report, page)
