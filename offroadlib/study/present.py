"""What a notebook shows its reader: tables as tables, figures with a caption, numbers with units.

Notebook cells call these instead of ``print(dict)`` or leaving a ``Path`` as the cell's value, so an
executed notebook carries no object reprs. Outside IPython (tests, scripts) they print plain text.

Examples:
    >>> print(markdown_table([{"model": "ours", "R": 0.96123}, {"model": "hand-made", "R": 0.7}]))
    | model | R |
    |---|---|
    | ours | 0.961 |
    | hand-made | 0.700 |
    >>> fmt(1234.5), fmt(float("nan")), fmt(3), fmt(0.5, unit="s")
    ('1234', 'n/a', '3', '0.500 s')
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

__all__ = ["fmt", "markdown_table", "table", "settings", "note", "figure", "counts"]


def fmt(v: Any, digits: int = 3, unit: str = "") -> str:
    """A number as a reader wants it: ``digits`` decimals below 100, none above, ``n/a`` for NaN/None."""
    if v is None or isinstance(v, bool):
        s = "n/a" if v is None else ("yes" if v else "no")
    elif isinstance(v, int):
        s = str(v)
    elif isinstance(v, float):
        s = "n/a" if not math.isfinite(v) else (f"{v:.0f}" if abs(v) >= 100 else f"{v:.{digits}f}")
    else:
        s = str(v)
    return f"{s} {unit}" if unit and s != "n/a" else s


def markdown_table(rows: Iterable[Mapping[str, Any]] | Mapping[str, Mapping[str, Any]],
                   columns: Optional[Sequence[str]] = None, digits: int = 3, index: str = "") -> str:
    """A Markdown table of ``rows`` (a list of dicts, or ``{row name: {column: value}}``).

    Args:
        rows: the rows; a mapping's keys become the first column, named ``index``.
        columns: which columns, in order (default: every key, in first-seen order).
        digits: decimals of floats.
        index: header of the first column when ``rows`` is a mapping.
    """
    if isinstance(rows, Mapping):
        rows = [{index or " ": name, **dict(r)} for name, r in rows.items()]
    rows = list(rows)
    if columns is None:
        columns = list(dict.fromkeys(k for r in rows for k in r))
    head = "| " + " | ".join(str(c) for c in columns) + " |\n|" + "---|" * len(columns)
    body = ["| " + " | ".join(fmt(r.get(c), digits) for c in columns) + " |" for r in rows]
    return "\n".join([head, *body])


def _display_markdown(text: str) -> None:
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display
    except ImportError:  # pragma: no cover - IPython comes with papermill
        print(text)
        return
    if get_ipython() is None:
        print(text)
    else:
        display(Markdown(text))


def table(rows: Any, columns: Optional[Sequence[str]] = None, caption: str = "", digits: int = 3,
          index: str = "") -> None:
    """Show ``rows`` as a table (see :func:`markdown_table`), with an optional caption line above it."""
    text = markdown_table(rows, columns, digits, index)
    _display_markdown((f"**{caption}**\n\n" if caption else "") + text)


def settings(obj: Any, caption: str = "", keys: Optional[Sequence[str]] = None) -> None:
    """Show a config (a dataclass or a mapping) as a two-column ``setting | value`` table of its plain
    fields (nested configs and arrays left out), instead of its repr."""
    import dataclasses

    d = dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else dict(obj)
    items = [(k, d[k]) for k in (keys or d) if k in d and isinstance(d[k], (int, float, str, bool, type(None)))]
    table([{"setting": k, "value": v} for k, v in items], ["setting", "value"], caption)


def note(text: str) -> None:
    """Show a line of Markdown (a result sentence, a warning) instead of printing a repr."""
    _display_markdown(text)


def counts(d: Mapping[str, Any], unit: str = "") -> str:
    """``{"behind": 3, "labelled": 10}`` -> ``"behind 3, labelled 10"`` (a count line for a sentence)."""
    return ", ".join(f"{k.replace('_', ' ')} {fmt(v, unit=unit)}" for k, v in d.items()
                     if not isinstance(v, (dict, list)))


def figure(fig: Any, run_dir: Optional[str | Path], name: Optional[str], caption: str) -> None:
    """Save ``fig`` as ``figures/<name>.png`` (when ``name``), show it, then its caption; close it.

    The caption says what to see in the figure. Returns nothing, so the cell's value is not a path.
    """
    import matplotlib.pyplot as plt

    if name and run_dir is not None:
        from .. import plots

        plots.save_figure(fig, run_dir, name)
    try:
        from IPython import get_ipython
        from IPython.display import display
        if get_ipython() is not None:
            display(fig)
    except ImportError:  # pragma: no cover
        pass
    plt.close(fig)
    _display_markdown(f"*{caption}*")
