"""``report.html``: the front page (:mod:`.frontpage`), then every executed notebook, as one light page.

One stylesheet (``report.css``, inlined), a table of contents, notebooks rendered with nbconvert's
``basic`` template (outputs and markdown, no code, no stderr), and every image re-encoded as a
palette PNG of at most :data:`MAX_WIDTH` px (thumbnails :data:`THUMB_WIDTH` px). The page is one
self-contained file; its size is printed by the runner and written in the footer.

:func:`offroadlib.study.runner.rebuild_report` makes the page again from an existing run folder (``study --report-only``).
"""
from __future__ import annotations

import base64
import html
import io
import re
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from ..io import read_json, read_yaml, write_text
from .rundir import RunDir, write_run_readme

__all__ = ["compress_png", "png_uri", "render_notebook", "build_report", "MAX_WIDTH", "THUMB_WIDTH"]

MAX_WIDTH, THUMB_WIDTH = 1100, 420
_NOISE = re.compile(r"^(Jupyter environment detected|\[Open3D (INFO|WARNING)\])")  # banners of imported libraries


def compress_png(data: bytes, max_width: int = MAX_WIDTH, colours: int = 256) -> bytes:
    """Re-encode PNG bytes: flattened on white, at most ``max_width`` px wide, ``colours``-colour palette.

    Examples:
        >>> import numpy as np; from PIL import Image
        >>> buf = io.BytesIO(); Image.fromarray(np.zeros((10, 3000, 4), np.uint8)).save(buf, "PNG")
        >>> Image.open(io.BytesIO(compress_png(buf.getvalue()))).size
        (1100, 4)
    """
    from PIL import Image

    img = Image.open(io.BytesIO(data))
    if img.mode in ("RGBA", "LA", "P"):
        img = img.convert("RGBA")
        flat = Image.new("RGB", img.size, (255, 255, 255))
        flat.paste(img, mask=img.getchannel("A"))
        img = flat
    img = img.convert("RGB")
    if img.width > max_width:
        img = img.resize((max_width, max(1, round(img.height * max_width / img.width))), Image.Resampling.LANCZOS)
    out = io.BytesIO()
    img.quantize(colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(out, "PNG", optimize=True)
    return out.getvalue() if out.tell() < len(data) else data


def png_uri(data: bytes, max_width: int = MAX_WIDTH) -> str:
    """A ``data:`` URI of the compressed PNG."""
    return "data:image/png;base64," + base64.b64encode(compress_png(data, max_width)).decode()


def _title(nb: Any, name: str) -> str:
    for c in nb.cells:
        if c.cell_type == "markdown":
            m = re.search(r"^#\s+(.+)$", c.source, re.M)
            if m:
                return m.group(1).strip()
    return name


def render_notebook(path: Path, name: str) -> tuple[str, str]:
    """``(title, HTML section)`` of one executed notebook: markdown and outputs, images compressed."""
    import nbformat
    from nbconvert import HTMLExporter

    nb = nbformat.read(path, as_version=4)
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        outs = []
        for o in c.get("outputs", []):
            if o.get("output_type") == "stream":
                if o.get("name") == "stderr":
                    continue  # warnings stay in the executed notebook; the reader's page leaves them out
                o["text"] = "".join(l for l in o.get("text", "").splitlines(True) if not _NOISE.match(l))
                if not o["text"].strip():
                    continue
            data = o.get("data", {})
            if "image/png" in data:
                data["image/png"] = png_uri(base64.b64decode(data["image/png"])).split(",", 1)[1]
            outs.append(o)
        c.outputs = outs
    exporter = HTMLExporter(template_name="basic", exclude_input=True, exclude_input_prompt=True,
                            exclude_output_prompt=True)
    body, _ = exporter.from_notebook_node(nb)
    body = re.sub(r"<a class=\"anchor-link\"[^>]*>.*?</a>", "", body)
    title = _title(nb, name)
    return title, f"<section class='notebook' id='nb-{html.escape(name[:2])}'>{body}</section>"


def _thumbs(run: RunDir) -> dict[str, str]:
    if not run.figures.is_dir():
        return {}
    return {p.stem: png_uri(p.read_bytes(), THUMB_WIDTH) for p in sorted(run.figures.glob("*.png"))}


def _css() -> str:
    return (resources.files("offroadlib.study") / "report.css").read_text(encoding="utf-8")


def build_report(run: RunDir, names: Sequence[str], profile: Mapping[str, Any],
                 timings: Optional[Mapping[str, float]] = None) -> Path:
    """Write ``<run>/report.html`` (and the run folder's ``README.md``) from what the run folder holds."""
    from .frontpage import front_page

    if timings:
        run.write_timings(dict(timings))
    timings = run.read_timings()
    metrics = read_json(run.metrics) if run.metrics.is_file() else {}
    prov = read_json(run.provenance) if run.provenance.is_file() else {}
    config = read_yaml(run.config) if run.config.is_file() else {}
    state = run.read_state()
    sections, toc, rendered = [], [], []
    for n in names:
        if run.notebook(n).is_file():
            rendered.append(n)
            title, sec = render_notebook(run.notebook(n), n)
            sections.append(sec)
            short = re.sub(r"\s*\(.*?\)", "", title.split(":")[0])
            toc.append(f"<a href='#nb-{html.escape(n[:2])}'>{html.escape(short)}</a>")
    front = front_page(profile, config, metrics, prov, state, timings, names, _thumbs(run), rendered)
    nav = ("<nav class='toc'><b>Results</b> <a href='#headline'>headline</a> <a href='#real'>real frames</a> "
           "<a href='#findings'>what it shows</a> <a href='#table2'>Table II</a> <a href='#figures'>figures</a> "
           "<a href='#status'>notebooks</a><br/><b>Notebooks</b> " + " ".join(toc) + "</nav>")
    name = html.escape(str(profile.get("name", config.get("profile", "?"))))
    head = (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'/><meta name='viewport' "
            f"content='width=device-width, initial-scale=1'/><title>offroadlib study: {name}</title>"
            f"<style>{_css()}</style></head><body><main><header class='top'><h1>offroadlib: results of "
            f"one study run (profile {name})</h1><p>Fine-grained off-road semantic segmentation and mapping via "
            f"contrastive learning (Gao et al., IROS 2021), reproduced. Every number below is read from this "
            f"run's <code>metrics.json</code>.</p></header>{nav}")
    body = head + front + "".join(sections)
    size = len(body.encode()) + 200
    page = body + (f"<footer>Page size {size / 1e6:.2f} MB, one file, one stylesheet; figures as palette PNG "
                   f"&le; {MAX_WIDTH} px wide. Run folder contents: <code>README.md</code>.</footer></main></body></html>\n")
    path = write_text(run.report, page)
    write_run_readme(run)
    return path
