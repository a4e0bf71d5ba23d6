"""Every artefact writer goes through a temporary file and a rename: when the process dies before the
rename (simulated by an ``os.replace`` that fails), the previous good file is left byte for byte and
no temporary file is left beside it. Covers io writers, checkpoints, model files, manifests, centres,
maps (PNG, npz, PLY), figures, run-folder state and metrics, and the report."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import offroadlib.io as oio


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _writers():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from offroadlib.method.checkpoint import save_checkpoint, save_model
    from offroadlib.method.cluster import save_centres
    from offroadlib.mapping.bev import BevGrid, SemanticMap
    from offroadlib.plots import save_figure
    from offroadlib.study.rundir import RunDir, write_metrics
    from offroadlib.config import TrainConfig
    from offroadlib.method.encoder import build_model

    def semantic_map(d):
        m = SemanticMap(BevGrid((2.0, 2.0), 1.0), 2, keep_points=True)
        m.add_points(np.array([[0.5, 0.5, 0.0]]), np.array([1]))
        return m

    def figure(d):
        fig = plt.figure()
        fig.add_subplot().plot([0, 1])
        save_figure(fig, d, "f")
        plt.close(fig)

    return {
        "write_bytes": (["x.bin"], lambda d: oio.write_bytes(d / "x.bin", b"new")),
        "write_json": (["x.json"], lambda d: oio.write_json(d / "x.json", {"a": 1})),
        "write_yaml": (["x.yaml"], lambda d: oio.write_yaml(d / "x.yaml", {"a": 1})),
        "write_npz": (["x.npz"], lambda d: oio.write_npz(d / "x.npz", a=np.zeros(3))),
        "write_png": (["x.png"], lambda d: oio.write_png(d / "x.png", np.zeros((4, 4), np.uint8))),
        "save_checkpoint": (["checkpoint.pt"], lambda d: save_checkpoint(d / "checkpoint.pt", {"epoch": 2})),
        "save_model": (["model.safetensors", "model.json"],
                       lambda d: save_model(d, build_model(TrainConfig(dim=8, width=0.0625, input_size=32)), {"a": 1})),
        "save_manifest": (["m.yaml"], lambda d: _save_manifest(d)),
        "save_centres": (["c.npz"], lambda d: save_centres(d / "c.npz", np.eye(2, 3))),
        "SemanticMap.save": (["bev_labels.png", "bev_confidence.png", "bev_counts.npz"], lambda d: semantic_map(d).save(d)),
        "SemanticMap.to_ply": (["m.ply"], lambda d: semantic_map(d).to_ply(d / "m.ply")),
        "save_figure": (["figures/f.png"], figure),
        "RunDir.write_state": (["state.json"], lambda d: RunDir(d).write_state({"01": {"status": "ok"}})),
        "write_metrics": (["metrics/01.json"], lambda d: write_metrics(d, "01", {"x": 1.0})),
        "RunDir.merge_metrics": (["metrics.json"], lambda d: RunDir(d).merge_metrics([])),
        "build_report": (["report.html"], lambda d: _report(d)),
    }


def _save_manifest(d: Path):
    from .faultkit import make_dataset
    from offroadlib.data.manifest import load_manifest, save_manifest

    m = load_manifest(make_dataset(d / "ds", n_frames=1))
    save_manifest(m, d / "ds" / "m.yaml")


def _report(d: Path):
    from offroadlib.study.report import build_report
    from offroadlib.study.rundir import RunDir

    build_report(RunDir(d), [], {"name": "x", "parameters": {}})


WRITERS = _writers()


@pytest.mark.parametrize("name", sorted(WRITERS))
def test_writer_is_atomic(tmp_path, monkeypatch, name):
    dests, write = WRITERS[name]
    d = tmp_path / "out"
    base = d / "ds" if name == "save_manifest" else d
    if name == "save_manifest":
        write(d)  # first, a good write (also makes the dataset)
    for rel in dests:
        (base / rel).parent.mkdir(parents=True, exist_ok=True)
        (base / rel).write_bytes(b"OLD GOOD CONTENT")
    before = _files(d)

    def crash(src, dst):
        raise OSError("simulated kill before the rename")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError):
        write(d)
    monkeypatch.undo()
    after = _files(d)
    assert after == before, f"{name} changed or left files: {sorted(set(after) ^ set(before))}"
