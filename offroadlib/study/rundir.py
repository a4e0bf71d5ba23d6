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
    report.html        the front page of results, then every executed notebook rendered in order
    README.md          what every file of the run folder is (:data:`RUN_FILES`, written with the report)
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from ..io import read_json, write_json

__all__ = ["RunDir", "write_metrics", "RUN_FILES", "describe", "write_run_readme"]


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

    # artefacts the notebooks write and later notebooks (and the segment / map commands) read
    @property
    def model(self) -> Path:
        """The main encoder's folder (``checkpoint.load_model`` reads it)."""
        return self.root / "model"

    @property
    def centres(self) -> Path:
        """The K-means centres (``cluster.save_centres`` / ``load_centres``)."""
        return self.root / "clusters" / "centres.npz"

    @property
    def student(self) -> Path:
        return self.root / "student"

    @property
    def segmentation(self) -> Path:
        return self.root / "segmentation"

    @property
    def map(self) -> Path:
        return self.root / "map"

    @property
    def cross_scene(self) -> Path:
        return self.root / "cross_scene"

    @property
    def real(self) -> Path:
        return self.root / "real"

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
        write_json(self.state_file, {"notebooks": notebooks, "timings": self.read_timings()})

    def read_timings(self) -> dict[str, Any]:
        """``{"data_seconds", "total_seconds"}`` of the last run (empty when not recorded)."""
        try:
            return dict(json.loads(self.state_file.read_text(encoding="utf-8")).get("timings") or {})
        except (OSError, ValueError, AttributeError):
            return {}

    def write_timings(self, timings: dict[str, Any]) -> None:
        write_json(self.state_file, {"notebooks": self.read_state(), "timings": timings})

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


# what each entry of a run folder is (fnmatch patterns; the first match wins; "dir/*" covers the whole folder)
RUN_FILES: tuple[tuple[str, str], ...] = (
    ("README.md", "this file: what every file of the run folder is"),
    ("report.html", "the report: front page of results (tables, findings, key figures), then every notebook; "
                    "one self-contained file, open it in a browser"),
    ("metrics.json", "every notebook's numbers, keyed by notebook; schema: docs/metrics.md"),
    ("metrics/*.json", "the numbers of one notebook (merged into metrics.json)"),
    ("config.yaml", "the final parameters of the run (profile + --set overrides), seeds, notebook order"),
    ("provenance.json", "git commit and dirty flag, package versions, Python, platform, hardware, data hashes"),
    ("state.json", "per notebook: resume key, status (ok / failed / stale), seconds; run timings"),
    ("notebooks/.*.running.ipynb", "a notebook being executed (or killed while it ran)"),
    ("notebooks/*.ipynb", "the executed notebook (outputs included); open in JupyterLab"),
    ("figures/*.png", "a key figure, as saved by its notebook (the report shows them)"),
    ("model/*", "the main encoder (notebook 02): weights, config, loss log, checkpoints; "
                "offroadlib.method.checkpoint.load_model reads the folder"),
    ("models/*", "encoders of the other training seeds (models/seed<s>/, each laid out like model/)"),
    ("clusters/centres.npz", "the K-means centres fitted on the training anchors (notebook 03; cluster.load_centres)"),
    ("clusters/*", "clustering artefacts (notebook 03)"),
    ("student/*", "the distilled dense student of the fast segmentation path (notebook 04)"),
    ("segmentation/*", "label maps of the segmented held-out frames (notebook 04, read by 05)"),
    ("map/*", "BEV maps of the drive: labels, confidence, vote counts, LiDAR-map point cloud (notebook 06)"),
    ("cross_scene/*", "per variant and training subset: the cross-scene encoders' configs and loss logs (notebook 07)"),
    ("real/*", "real frames (notebook 08): imported and grouped manifests with simulated anchors, the RUGD-trained model"),
)


def describe(rel: str) -> Optional[str]:
    """What the run-folder entry ``rel`` (a POSIX path relative to the run folder) is; None if unknown.

    Examples:
        >>> describe("figures/04_segmentations.png").startswith("a key figure")
        True
        >>> describe("map/bev_lidar_points.ply").startswith("BEV maps"), describe("mystery.bin")
        (True, None)
    """
    from fnmatch import fnmatchcase

    for pattern, what in RUN_FILES:
        head = pattern.split("/")[0]
        if fnmatchcase(rel, pattern) or (pattern.endswith("/*") and rel.split("/")[0] == head and "/" in rel):
            return what
    return None


def write_run_readme(run: RunDir) -> Path:
    """Write ``<run>/README.md``: every file of the run folder (folders of many files as one line) and what it is."""
    from ..io import write_text

    entries: dict[str, list[str]] = {}
    for p in sorted(run.root.rglob("*")):
        if p.is_file():
            rel = p.relative_to(run.root).as_posix()
            what = describe(rel) or "not described (written by a notebook; see its section of the report)"
            entries.setdefault(what, []).append(rel)
    if not (run.root / "README.md").is_file():  # the first write lists itself too
        entries.setdefault(str(describe("README.md")), []).insert(0, "README.md")
    lines = [f"# Run folder `{run.root.name}`", "",
             "Written by `python -m offroadlib study`; `report.html` is the place to start.", "",
             "| file | what it is |", "|---|---|"]
    for what, files in entries.items():
        shown = ", ".join(f"`{f}`" for f in files[:4]) + (f" and {len(files) - 4} more" if len(files) > 4 else "")
        lines.append(f"| {shown} | {what} |")
    return write_text(run.root / "README.md", "\n".join(lines) + "\n")
