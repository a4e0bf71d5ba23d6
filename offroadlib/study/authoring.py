"""Build the study notebooks from their plain-text twins (``nb_sources/NN_name.nbpy``).

The twins use the percent format (as jupytext writes it): ``# %%`` starts a code cell,
``# %% [markdown]`` a markdown cell (each line's leading ``# `` is stripped), ``# %% tags=["parameters"]``
the papermill parameters cell. The notebooks are written without outputs, execution counts or
noisy metadata, so their diffs stay readable. Rebuild after editing a twin::

    python -m offroadlib.study.authoring            # writes notebooks/NN_name.ipynb
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

__all__ = ["SOURCES", "KERNELSPEC", "parse_percent", "clean_notebook", "build_all"]

SOURCES = Path(__file__).resolve().parent / "nb_sources"
KERNELSPEC = {"name": "python3", "display_name": "Python 3 (offroadlib)", "language": "python"}
_HEADER = re.compile(r"^# %%(?P<md> \[markdown\])?(?: tags=(?P<tags>\[.*\]))?\s*$")


def parse_percent(text: str):
    """Parse percent-format text into a clean ``nbformat`` v4 notebook.

    Examples:
        >>> nb = parse_percent('# %% [markdown]\\n# Hello\\n# %% tags=["parameters"]\\nx = 1\\n# %%\\nprint(x)\\n')
        >>> [(c.cell_type, c.source) for c in nb.cells]
        [('markdown', 'Hello'), ('code', 'x = 1'), ('code', 'print(x)')]
        >>> nb.cells[1].metadata["tags"]
        ['parameters']
    """
    import nbformat

    cells, kind, tags, lines = [], None, [], []

    def flush() -> None:
        if kind is None:
            return
        src = "\n".join(lines).strip("\n")
        if kind == "markdown":
            src = "\n".join(l[2:] if l.startswith("# ") else l.lstrip("#") for l in src.splitlines())
            cell = nbformat.v4.new_markdown_cell(src)
        else:
            cell = nbformat.v4.new_code_cell(src)
        if tags:
            cell.metadata["tags"] = tags
        cells.append(cell)

    for line in text.splitlines():
        m = _HEADER.match(line)
        if m:
            flush()
            kind = "markdown" if m.group("md") else "code"
            tags = json.loads(m.group("tags")) if m.group("tags") else []
            lines = []
        elif kind is not None:
            lines.append(line)
    flush()
    nb = nbformat.v4.new_notebook()
    nb.cells = cells
    return clean_notebook(nb)


def clean_notebook(nb):
    """Strip outputs, execution counts, cell ids' noise and metadata other than kernelspec/language."""
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i:02d}"
        c.metadata = {k: v for k, v in c.metadata.items() if k == "tags"}
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
    return nb


def build_all(src: str | Path = SOURCES, out: str | Path | None = None) -> list[Path]:
    """Write ``out/NN_name.ipynb`` for every ``src/NN_name.nbpy``; return the paths written."""
    import nbformat

    from .runner import DEFAULT_NOTEBOOKS
    from ..io import write_text

    out = Path(out) if out is not None else DEFAULT_NOTEBOOKS
    written = []
    for p in sorted(Path(src).glob("[0-9][0-9]_*.nbpy")):
        nb = parse_percent(p.read_text(encoding="utf-8"))
        written.append(write_text(out / f"{p.stem}.ipynb", nbformat.writes(nb) + "\n"))
    return written


if __name__ == "__main__":  # pragma: no cover
    for path in build_all(*sys.argv[1:3]):
        print(path)
