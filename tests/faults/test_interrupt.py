"""Interrupted work: a SIGKILLed training run resumes to the same weights and losses as an
uninterrupted one; a killed study resumes redoing only the killed notebook; atomic writes never
leave a torn file under a kill."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
import torch
import yaml
from safetensors.torch import load_file

from .faultkit import PY, REPO, make_dataset
from offroadlib.method.checkpoint import load_checkpoint

SETS = {"steps": 180, "steps_per_epoch": 60, "batch_size": 4, "n_neg": 2, "fg_size": 4, "bg_scale": 2,
        "input_size": 32, "dim": 8, "width": 0.0625, "num_threads": 1, "device": "cpu", "seed": 7}
ENV = dict(os.environ, PYTHONWARNINGS="ignore", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def _train_cmd(manifest: Path, out: Path, resume: bool = False) -> list[str]:
    cmd = [PY, "-m", "offroadlib", "train", "--manifest", str(manifest), "--out", str(out), "--no-progress"]
    for k, v in SETS.items():
        cmd += ["--set", f"{k}={v}"]
    return cmd + (["--resume"] if resume else [])


def _wait_for(pred, timeout: float, proc: subprocess.Popen | None = None, poll: float = 0.02) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        if proc is not None and proc.poll() is not None:
            return bool(pred())
        time.sleep(poll)
    return False


def _epoch_of(ck: Path) -> int:
    return int(load_checkpoint(ck)["epoch"])


def test_killed_training_resumes_bit_identical(tmp_path):
    manifest = make_dataset(tmp_path / "ds", n_frames=4)
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    # the uninterrupted run and the run to be killed start together (2 cores, one thread each)
    p_ref = subprocess.Popen(_train_cmd(manifest, ref), cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p_cut = subprocess.Popen(_train_cmd(manifest, cut), cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        ck = cut / "checkpoint.pt"
        assert _wait_for(ck.exists, 240, p_cut), f"no epoch-1 checkpoint: {p_cut.communicate()[1][-2000:]!r}"
        t_seen = time.monotonic()
        epoch1_s = float(load_checkpoint(ck)["epoch_s"][0])  # how long an epoch takes on this machine
        time.sleep(max(0.0, 0.4 * epoch1_s - (time.monotonic() - t_seen)))  # ~40 % into epoch 2
        p_cut.send_signal(signal.SIGKILL)
        p_cut.wait(30)
    finally:
        if p_cut.poll() is None:
            p_cut.kill()
    assert p_cut.returncode == -signal.SIGKILL
    killed_epoch = _epoch_of(ck)  # the checkpoint a kill left is whole and loads
    assert killed_epoch == 1, f"kill came too late (checkpoint of epoch {killed_epoch})"
    assert not (cut / "model.safetensors").exists() and not (cut / "loss.csv").exists()
    out_ref, err_ref = p_ref.communicate(timeout=300)
    assert p_ref.returncode == 0, err_ref[-2000:]

    p_res = subprocess.run(_train_cmd(manifest, cut, resume=True), cwd=REPO, env=ENV, capture_output=True,
                           text=True, timeout=300)
    assert p_res.returncode == 0, p_res.stderr[-2000:]
    a, b = load_file(str(ref / "model.safetensors")), load_file(str(cut / "model.safetensors"))
    assert sorted(a) == sorted(b) and len(a) > 0
    for k in a:
        assert torch.equal(a[k], b[k]), f"tensor {k} differs after resume"
    assert (ref / "loss.csv").read_text() == (cut / "loss.csv").read_text()
    la, lb = (json.loads((d / "train_log.json").read_text()) for d in (ref, cut))
    assert la["final_loss"] == lb["final_loss"] and lb["resumed_from_epoch"] == 1
    assert len((ref / "loss.csv").read_text().splitlines()) == 1 + SETS["steps"]
    leftovers = [p.name for p in cut.iterdir() if p.name.startswith(".")]
    assert not leftovers, f"temporary files left behind: {leftovers}"


# --- atomic writes under SIGKILL -----------------------------------------------------------------------
WRITER = r"""
import sys
from offroadlib.io import write_json
dest, n = sys.argv[1], int(sys.argv[2])
payloads = [{"tag": t, "data": [t] * n} for t in ("A", "B")]
print("ready", flush=True)
i = 0
while True:
    write_json(dest, payloads[i % 2])
    i += 1
"""


def test_kill_during_atomic_writes_never_tears_a_file(tmp_path):
    """A writer rewrites a ~2 MB JSON in a loop; SIGKILL at 6 moments: the file always parses whole."""
    dest = tmp_path / "metrics.json"
    n = 200_000
    seen = set()
    for i in range(6):
        p = subprocess.Popen([PY, "-c", WRITER, str(dest), str(n)], cwd=REPO, env=ENV, stdout=subprocess.PIPE, text=True)
        try:
            assert p.stdout.readline().strip() == "ready"
            assert _wait_for(dest.exists, 60, p)
            time.sleep(0.05 + 0.13 * i)
            p.send_signal(signal.SIGKILL)
            p.wait(30)
        finally:
            if p.poll() is None:
                p.kill()
        doc = json.loads(dest.read_text())  # a torn file would not parse
        assert doc["tag"] in ("A", "B") and len(doc["data"]) == n and set(doc["data"]) == {doc["tag"]}
        seen.add(doc["tag"])


# --- the study runner ----------------------------------------------------------------------------------
BODY = """
import json, pathlib, time
run = pathlib.Path(run_dir)
if pathlib.Path(slow_flag).exists():
    (run / "{name}.started").write_text("x")
    time.sleep(120)
out = run / "metrics" / "{name}.json"
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(json.dumps({{"value": 1}}))
"""


def _nb(folder: Path, name: str, slow: bool) -> None:
    nb = nbformat.v4.new_notebook()
    p = nbformat.v4.new_code_cell('run_dir = ""\nslow_flag = ""')
    p.metadata["tags"] = ["parameters"]
    body = BODY.format(name=name) if slow else BODY.replace("if pathlib.Path(slow_flag).exists()", "if False").format(name=name)
    nb.cells = [p, nbformat.v4.new_code_cell(body)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, folder / f"{name}.ipynb")


def test_killed_study_resumes_only_the_killed_notebook(tmp_path):
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    flag = tmp_path / "SLOW"
    flag.write_text("x")
    for name, slow in (("01_first", False), ("02_second", True), ("03_third", False)):
        _nb(nbs, name, slow)
    prof = tmp_path / "dummy.yaml"
    prof.write_text(yaml.safe_dump({"name": "dummy", "data": {}, "parameters": {"slow_flag": str(flag)}}))
    run = tmp_path / "run"
    cmd = [PY, "-m", "offroadlib", "study", "--profile", str(prof), "--notebooks", str(nbs), "--out", str(run),
           "--no-report", "--resume"]
    p = subprocess.Popen(cmd, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)  # own process group: the kernel dies with the runner
    try:
        assert _wait_for((run / "02_second.started").exists, 240, p), p.communicate(timeout=5)[0][-2000:]
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    state = json.loads((run / "state.json").read_text())["notebooks"]
    assert state["01_first"]["status"] == "ok" and state["02_second"]["status"] == "running"
    assert "03_third" not in state
    first_nb = run / "notebooks" / "01_first.ipynb"
    before = (first_nb.stat().st_mtime_ns, first_nb.read_bytes())
    flag.unlink()
    r = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "01_first: unchanged, skipped" in r.stdout
    assert "02_second: running" in r.stdout and "03_third: running" in r.stdout
    assert (first_nb.stat().st_mtime_ns, first_nb.read_bytes()) == before
    state = json.loads((run / "state.json").read_text())["notebooks"]
    assert {k: v["status"] for k, v in state.items()} == {"01_first": "ok", "02_second": "ok", "03_third": "ok"}
    assert json.loads((run / "metrics.json").read_text()) == {n: {"value": 1} for n in ("01_first", "02_second", "03_third")}


def test_kill_during_a_rerun_keeps_the_previous_executed_notebook(tmp_path):
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    flag = tmp_path / "SLOW"
    _nb(nbs, "01_first", False)
    _nb(nbs, "02_second", True)
    nb2 = nbformat.read(nbs / "02_second.ipynb", as_version=4)
    nb2.cells[0].source += "\nversion = 1"  # a parameter only 02 declares: changing it reruns 02 alone
    nbformat.write(nb2, nbs / "02_second.ipynb")
    prof = tmp_path / "dummy.yaml"
    run = tmp_path / "run"

    def cmd(version):
        prof.write_text(yaml.safe_dump({"name": "dummy", "data": {}, "parameters": {"slow_flag": str(flag), "version": version}}))
        return [PY, "-m", "offroadlib", "study", "--profile", str(prof), "--notebooks", str(nbs), "--out", str(run),
                "--no-report", "--resume"]

    r = subprocess.run(cmd(1), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    good = (run / "notebooks" / "02_second.ipynb").read_bytes()
    flag.write_text("x")
    p = subprocess.Popen(cmd(2), cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        assert _wait_for((run / "02_second.started").exists, 240, p), p.communicate(timeout=5)[0][-2000:]
        time.sleep(0.5)
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert json.loads((run / "state.json").read_text())["notebooks"]["02_second"]["status"] == "running"
    assert (run / "notebooks" / "02_second.ipynb").read_bytes() == good, "a half-run notebook replaced the good one"
