"""``python -m offroadlib bench``: JSON keys and values of each subcommand on tiny inputs (nothing timed)."""
from __future__ import annotations

import json

import pytest

from offroadlib.cli import main


@pytest.fixture(scope="module")
def dense_json(tmp_path_factory):
    import contextlib
    import io

    work = tmp_path_factory.mktemp("bench")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["bench", "dense", "--quick", "--json", "--frames", "1", "--work", str(work),
                   "--out", str(work / "dense.json")])
    assert rc == 0
    return json.loads(buf.getvalue()), work


def test_bench_dense_json(dense_json):
    r, work = dense_json
    assert json.loads((work / "dense.json").read_text())["ratio"] == r["ratio"]
    for k in ("exact_s", "fast_s", "ratio", "agreement", "per_frame", "n_windows", "targets", "hardware", "paper"):
        assert k in r
    row = r["per_frame"][0]
    assert r["frames"] == 1 and row["ratio"] == pytest.approx(row["exact_s"] / row["fast_s"])
    assert row["exact_cpu_s"] > 0 and row["fast_cpu_s"] > 0 and r["cpu_ratio"] == pytest.approx(row["cpu_ratio"])
    assert 0.0 <= r["agreement"] <= 1.0 and row["n_pixels"] > 0 and r["n_windows"] > 0
    for path in ("exact", "fast"):
        assert 0.0 <= r[path]["miou"] <= 1.0 and 0.0 <= r[path]["anchor_accuracy"] <= 1.0
    assert r["hardware"]["cores"] >= 1 and r["hardware"]["cpu"] and r["paper"]["ms_per_patch"] == 30.0
    assert set(r["targets"]) == {"ratio>=50", "fast_s<0.25", "agreement>=0.90"}
    # models were cached in the work folder for the next run
    assert (work / "teacher" / "model.safetensors").is_file() and (work / "student" / "student.safetensors").is_file()


def test_bench_dense_table_reuses_models(dense_json, capsys):
    _, work = dense_json
    assert main(["bench", "dense", "--quick", "--frames", "1", "--work", str(work)]) == 0
    out = capsys.readouterr()
    assert "ratio" in out.out and "hardware:" in out.out and "30 ms per patch" in out.out
    assert "training a teacher" not in out.err and "distilling" not in out.err


def test_bench_train_json(dense_json, capsys):
    _, work = dense_json
    assert main(["bench", "train", "--quick", "--json", "--steps", "2", "--work", str(work)]) == 0
    r = json.loads(capsys.readouterr().out)
    for k in ("sample_s", "augment_s", "forward_backward_s", "step_s", "samples_per_s", "data_share"):
        assert r[k] > 0
    assert r["step_s"] == pytest.approx(r["sample_s"] + r["augment_s"] + r["forward_backward_s"])
    assert r["data_share"] == pytest.approx((r["sample_s"] + r["augment_s"]) / r["step_s"])
    assert r["patches_per_step"] == 8 * (2 + 4)
    assert r["cpu_s_total"] > 0 and 0 < r["cpu_share"] <= 1.5


def test_bench_bev_json(capsys, tmp_path):
    assert main(["bench", "bev", "--points", "20000", "--size", "20", "--repeats", "1", "--json",
                 "--work", str(tmp_path)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_points"] == 20000 and r["accumulated_per_repeat"] + r["unlabelled"] + r["outside_grid"] == 20000


def test_bench_bad_arguments(capsys, tmp_path):
    assert main(["bench", "dense", "--frames", "0", "--work", str(tmp_path)]) == 1
    assert "--frames" in capsys.readouterr().err
    assert main(["bench", "bev", "--points", "0", "--work", str(tmp_path)]) == 1
    with pytest.raises(SystemExit):
        main(["bench", "nothing"])
