"""study.needs and the runner: a camera-only drive skips the notebooks that project into the world."""
from __future__ import annotations

import nbformat
import numpy as np
from PIL import Image

from offroadlib.data.manifest import Manifest, load_manifest, save_manifest
from offroadlib.data.records import Calibration, Frame
from offroadlib.study import needs, runner


def _camera_only(tmp_path):
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "a.png")
    m = Manifest(dataset="x", calibration=Calibration(image_size=(8, 8)), frames=[Frame(id="0", image="a.png")])
    save_manifest(m, tmp_path / "m.yaml")
    return tmp_path / "m.yaml"


def test_missing_needs(tmp_path):
    m = load_manifest(_camera_only(tmp_path))
    assert needs.missing(m) == {"intrinsics", "lidar"}
    assert needs.skip_reason("06_mapping", m) == "the data has no camera intrinsics (calibration.K)"
    with_k = m.model_copy(update={"calibration": m.calibration.model_copy(update={"K": [[4, 0, 4], [0, 4, 4], [0, 0, 1]]})})
    assert needs.skip_reason("06_mapping", with_k) is None
    assert needs.skip_reason("05_lidar_analysis", with_k) == "the data has no LiDAR scans (frame.lidar)"


def test_runner_skips_and_records_why(tmp_path, monkeypatch):
    mpath = _camera_only(tmp_path)
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("run_dir = 'x'", metadata={"tags": ["parameters"]}),
                nbformat.v4.new_code_cell("raise RuntimeError('must not run')")]
    nbformat.write(nb, nbs / "05_lidar_analysis.ipynb")
    monkeypatch.setattr(runner, "prepare_data", lambda *a, **k: [mpath])
    logs: list[str] = []
    rc = runner.run_study({"name": "t", "parameters": {}, "data": {}}, tmp_path / "run", notebooks_dir=nbs,
                          report=False, log=logs.append, code_key="k")
    state = runner.RunDir(tmp_path / "run").read_state()
    assert rc == 0 and state["05_lidar_analysis"]["status"] == "skipped"
    assert "no camera intrinsics" in state["05_lidar_analysis"]["error"]
    assert any("05_lidar_analysis: skipped: the data has no camera intrinsics" in line for line in logs)
