"""The committed notebooks are clean: no outputs, no execution counts, no noisy metadata, a
parameters cell of plain values, no sys.path hacks or star imports, and each one matches the
py:percent source jupytext pairs it with (notebooks/NN_name.py; rebuild with `make notebooks`)."""
from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

import jupytext

from offroadlib.study import pairing, plan, runner

NOTEBOOKS = sorted(plan.DEFAULT_NOTEBOOKS.glob("*.ipynb"))


def problems(nb) -> list[str]:
    """Every way ``nb`` is not clean (empty when clean)."""
    out = []
    if set(nb.metadata) - {"kernelspec", "language_info"}:
        out.append(f"notebook metadata has {sorted(set(nb.metadata) - {'kernelspec', 'language_info'})}")
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    if len(params) != 1:
        out.append(f"{len(params)} cells tagged 'parameters' (need exactly 1)")
    for i, c in enumerate(nb.cells):
        if set(c.metadata) - {"tags"}:
            out.append(f"cell {i} metadata has {sorted(set(c.metadata) - {'tags'})}")
        if c.cell_type != "code":
            continue
        if c.get("outputs"):
            out.append(f"cell {i} has outputs")
        if c.get("execution_count") is not None:
            out.append(f"cell {i} has execution count {c.execution_count}")
        if re.search(r"sys\.path|import \*", c.source):
            out.append(f"cell {i} has a sys.path hack or a star import")
    return out


def test_checker_catches_dirty_notebooks():
    nb = pairing.clean_notebook(jupytext.reads("# %% tags=[\"parameters\"]\nx = 1\n\n# %%\nprint(x)\n", fmt="py:percent"))
    assert problems(nb) == []  # star import is in a second cell: caught below
    nb.cells[1].source = "from os import *"
    nb.cells[1].outputs = [nbformat.v4.new_output("stream", text="hi")]
    nb.cells[1].execution_count = 3
    nb.metadata["widgets"] = {}
    nb.cells[0].metadata["tags"] = []
    got = problems(nb)
    assert len(got) == 5, got


def test_every_study_notebook_exists():
    names = {p.stem for p in NOTEBOOKS}
    sources = {p.stem for p in plan.DEFAULT_NOTEBOOKS.glob("[0-9][0-9]_*.py")}
    assert names == sources, f"notebooks and their .py sources differ: {names ^ sources}"
    assert names <= set(runner.NOTEBOOKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_clean_and_matches_its_twin(path: Path):
    nb = nbformat.read(path, as_version=4)
    assert problems(nb) == []
    params = plan.notebook_parameters(path)  # raises when a value is not a plain literal
    assert "run_dir" in params
    twin = pairing.read_source(pairing.source_of(path))
    assert nbformat.writes(twin) == nbformat.writes(nb), "the pair differs: run `make notebooks`"
    last = [c for c in nb.cells if c.cell_type == "code"][-1].source
    assert "write_metrics" in last and f'"{path.stem}"' in last, "the last code cell must write the notebook's metrics"
    end = nb.cells[-1]
    assert end.cell_type == "markdown" and end.source.startswith("## Try this") and "--set" in end.source, \
        "the notebook must end with a '## Try this' cell of overrides"
    keys = re.findall(r"^- `(\w+)=", end.source, re.M)
    assert len(keys) >= 2, "'Try this' lists at least two overrides"
    known = set(plan.load_profile("quick")["parameters"])
    assert set(keys) <= known, f"'Try this' overrides keys the profile lacks: {set(keys) - known}"


def test_pairing_config_and_round_trip(tmp_path):
    """jupytext pairs the folder's notebooks with py:percent files (``make lab`` saves both), and a
    notebook written back to the percent format gives its source unchanged (no header, only tags)."""
    import tomllib

    cfg = tomllib.loads((plan.DEFAULT_NOTEBOOKS / "jupytext.toml").read_text())
    assert set(cfg["formats"].split(",")) == {"ipynb", "py:percent"}
    for path in NOTEBOOKS:
        py = pairing.source_of(path).read_text()
        assert jupytext.writes(nbformat.read(path, as_version=4), fmt="py:percent",
                               config=jupytext.config.JupytextConfiguration(**cfg)) == py, path.name


def test_sync_takes_an_edit_made_in_the_notebook(tmp_path):
    """An edit saved to the .ipynb only (the newer file) reaches the .py; the .ipynb is written clean."""
    import os
    import shutil

    for name in ("jupytext.toml", "01_annotations.py", "01_annotations.ipynb"):
        shutil.copy(plan.DEFAULT_NOTEBOOKS / name, tmp_path / name)
    nb = nbformat.read(tmp_path / "01_annotations.ipynb", as_version=4)
    nb.cells[0].source += "\n\nAn edit made in the lab."
    nb.cells[2].outputs = [nbformat.v4.new_output("stream", text="hi")]
    nbformat.write(nb, tmp_path / "01_annotations.ipynb")
    t = (tmp_path / "01_annotations.py").stat().st_mtime
    os.utime(tmp_path / "01_annotations.ipynb", (t + 10, t + 10))
    pairing.sync(tmp_path)
    assert "# An edit made in the lab." in (tmp_path / "01_annotations.py").read_text()
    back = nbformat.read(tmp_path / "01_annotations.ipynb", as_version=4)
    assert problems(back) == [] and back.cells[0].source.endswith("An edit made in the lab.")
