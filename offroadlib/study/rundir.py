"""The run folder: where a study writes its executed notebooks, artefacts and records.

Layout of ``<run>/`` (one study run)::

    config.yaml        final merged parameters (profile + overrides), seeds
    provenance.json    git commit and dirty flag, package versions, manifest hashes
    state.json         per notebook: resume key, status, elapsed seconds
    metrics/<nb>.json  numbers written by notebook ``<nb>`` (its last cell)
    metrics.json       the merge of ``metrics/*.json``, keyed by notebook
    notebooks/<nb>.ipynb  the executed notebooks
    figures/<nb>_<name>.png  key figures (the report's front page shows them)
    model/, clusters/, map/, cross_scene/, ...  artefacts that later notebooks read
    report.html        every executed notebook rendered in order, with a front page
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io import read_json, write_json

__all__ = ["RunDir", "write_metrics"]


@dataclass(frozen=True)
class RunDir:
    """Paths inside one run folder (nothing is created until written).

    Examples:
        >>> r = RunDir("runs/x")
        >>> r.metrics_file("01_annotations").as_posix()
        'runs/x/metrics/01_annotations.json'
    """

    root: Path

    def __init__(self, root: str | Path) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def config(self) -> Path:
        return self.root / "config.yaml"

    @property
    def provenance(self) -> Path:
        return self.root / "provenance.json"

    @property
    def state_file(self) -> Path:
        return self.root / "state.json"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.json"

    @property
    def report(self) -> Path:
        return self.root / "report.html"

    @property
    def figures(self) -> Path:
        return self.root / "figures"

    def notebook(self, name: str) -> Path:
        """Executed copy of notebook ``name`` (without ``.ipynb``)."""
        return self.root / "notebooks" / f"{name}.ipynb"

    def metrics_file(self, name: str) -> Path:
        return self.root / "metrics" / f"{name}.json"

    def read_state(self) -> dict[str, Any]:
        """``state.json`` as a dict (empty when absent or unreadable)."""
        if not self.state_file.is_file():
            return {}
        try:
            return dict(json.loads(self.state_file.read_text(encoding="utf-8")).get("notebooks", {}))
        except (OSError, ValueError):
            return {}

    def write_state(self, notebooks: dict[str, Any]) -> None:
        write_json(self.state_file, {"notebooks": notebooks})

    def merge_metrics(self, names: list[str]) -> dict[str, Any]:
        """Merge ``metrics/<nb>.json`` of ``names`` (those present) into ``metrics.json``; return it."""
        merged = {n: read_json(self.metrics_file(n)) for n in names if self.metrics_file(n).is_file()}
        write_json(self.metrics, merged)
        return merged


def write_metrics(run_dir: str | Path, name: str, metrics: dict[str, Any]) -> Path:
    """Write a notebook's numbers to ``<run_dir>/metrics/<name>.json`` (the notebook's last call).

    Args:
        run_dir: the run folder (the notebook's ``run_dir`` parameter).
        name: the notebook name, e.g. ``"02_training"``.
        metrics: JSON-serialisable numbers (numpy scalars and arrays are converted).
    Returns:
        The path written.
    """
    return write_json(RunDir(run_dir).metrics_file(name), metrics)
