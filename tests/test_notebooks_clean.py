"""The committed notebooks are clean: no outputs, no execution counts, no noisy metadata, a
parameters cell of plain values, no sys.path hacks or star imports, and each one matches its
plain-text twin in offroadlib/study/nb_sources (rebuild with `python -m offroadlib.study.authoring`)."""
from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

from offroadlib.study import authoring, runner

NOTEBOOKS = sorted(runner.DEFAULT_NOTEBOOKS.glob("*.ipynb"))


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
    nb = authoring.parse_percent("# %% tags=[\"parameters\"]\nx = 1\n# %%\nprint(x)\n")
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
    sources = {p.stem for p in authoring.SOURCES.glob("*.nbpy")}
    assert names == sources, f"notebooks and twins differ: {names ^ sources}"
    assert names <= set(runner.NOTEBOOKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_clean_and_matches_its_twin(path: Path):
    nb = nbformat.read(path, as_version=4)
    assert problems(nb) == []
    params = runner.notebook_parameters(path)  # raises when a value is not a plain literal
    assert "run_dir" in params
    twin = authoring.parse_percent((authoring.SOURCES / f"{path.stem}.nbpy").read_text())
    assert nbformat.writes(twin) == nbformat.writes(nb), "rebuild: python -m offroadlib.study.authoring"
    last = [c for c in nb.cells if c.cell_type == "code"][-1].source
    assert "write_metrics" in last and f'"{path.stem}"' in last, "the last code cell must write the notebook's metrics"
    end = nb.cells[-1]
    assert end.cell_type == "markdown" and end.source.startswith("## Try this") and "--set" in end.source, \
        "the notebook must end with a '## Try this' cell of overrides"
    keys = re.findall(r"^- `(\w+)=", end.source, re.M)
    assert len(keys) >= 2, "'Try this' lists at least two overrides"
    known = set(runner.load_profile("quick")["parameters"])
    assert set(keys) <= known, f"'Try this' overrides keys the profile lacks: {set(keys) - known}"
