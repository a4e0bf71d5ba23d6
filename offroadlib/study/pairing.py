"""The study notebooks as jupytext pairs: ``notebooks/NN_name.py`` (py:percent, the source) beside
``notebooks/NN_name.ipynb`` (what papermill runs), paired by ``notebooks/jupytext.toml``.

Edit the ``.py`` (or the notebook in ``make lab``: jupytext saves both files of a pair), then run
``make notebooks`` (``python -m offroadlib.study.pairing``): it takes each pair's newer side
(``jupytext --sync``) and writes the ``.ipynb`` again from the ``.py`` without outputs, execution
counts or metadata other than the kernel (cell ids ``cell-00``, ``cell-01``, ...), so diffs stay
readable. ``tests/test_notebooks_clean.py`` checks that every pair agrees and is clean.
"""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["NOTEBOOKS_DIR", "KERNELSPEC", "read_source", "clean_notebook", "source_of", "sync"]

NOTEBOOKS_DIR = Path(__file__).resolve().parents[2] / "notebooks"
KERNELSPEC = {"name": "python3", "display_name": "Python 3 (offroadlib)", "language": "python"}
FORMAT = "py:percent"


def read_source(path: str | Path):
    """The clean notebook of a py:percent source (:func:`clean_notebook` of jupytext's reading).

    Examples:
        >>> import tempfile
        >>> p = Path(tempfile.mkdtemp()) / "00_demo.py"
        >>> _ = p.write_text('# %% [markdown]\\n# Hello\\n\\n# %% tags=["parameters"]\\nx = 1\\n\\n# %%\\nprint(x)\\n')
        >>> nb = read_source(p)
        >>> [(c.cell_type, c.source) for c in nb.cells], nb.cells[1].metadata["tags"]
        ([('markdown', 'Hello'), ('code', 'x = 1'), ('code', 'print(x)')], ['parameters'])
    """
    import jupytext

    return clean_notebook(jupytext.read(Path(path), fmt=FORMAT))


def clean_notebook(nb):
    """Strip outputs, execution counts and metadata other than the kernel and the cells' tags; number
    the cell ids."""
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    nb.nbformat, nb.nbformat_minor = 4, 5
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i:02d}"
        c.metadata = {k: v for k, v in c.metadata.items() if k == "tags"}
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
        else:
            c.pop("outputs", None)
            c.pop("execution_count", None)
    return nb


def source_of(notebook: str | Path) -> Path:
    """The ``.py`` source paired with ``NN_name.ipynb``."""
    return Path(notebook).with_suffix(".py")


def sync(folder: str | Path = NOTEBOOKS_DIR) -> list[Path]:
    """Bring every pair of ``folder`` in line (the newer side wins, as ``jupytext --sync``), then write
    each ``.ipynb`` clean from its ``.py``. Returns the notebooks written."""
    import nbformat
    from jupytext.cli import jupytext as jupytext_cli

    from ..io import write_text

    folder = Path(folder)
    written = []
    for py in sorted(folder.glob("[0-9][0-9]_*.py")):
        ipynb = py.with_suffix(".ipynb")
        if ipynb.is_file() and ipynb.stat().st_mtime > py.stat().st_mtime:
            jupytext_cli(["--quiet", "--sync", str(ipynb)])  # an edit saved to the .ipynb only: back into the .py
        written.append(write_text(ipynb, nbformat.writes(read_source(py)) + "\n"))
    return written


if __name__ == "__main__":  # pragma: no cover
    for path in sync(*sys.argv[1:2]):
        print(path)
