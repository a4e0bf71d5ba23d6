"""The study runner: profiles, overrides, papermill execution, resume, failure, report, provenance.

The runner tests use a set of three tiny dummy notebooks (seconds each); the end-to-end test runs the
real notebooks with the tiny profile (a few minutes) and checks every expected metric.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import nbformat
import pytest
import numpy as np
import yaml

from offroadlib.cli import main
from offroadlib.errors import OffroadError
from offroadlib.study import plan, runner
from offroadlib.study.rundir import RunDir

BODY = """
import json, pathlib
out = pathlib.Path(run_dir) / "metrics" / "{name}.json"
out.parent.mkdir(parents=True, exist_ok=True)
if {fail_expr}:
    raise ValueError("boom in {name}")
prev = sorted(p.name for p in out.parent.glob("*.json"))
out.write_text(json.dumps({{"value": {value_expr}, "seen": len(prev)}}))
"""


def _nb(folder: Path, name: str, params: str, fail_expr: str, value_expr: str) -> None:
    nb = nbformat.v4.new_notebook()
    p = nbformat.v4.new_code_cell(params)
    p.metadata["tags"] = ["parameters"]
    nb.cells = [nbformat.v4.new_markdown_cell(f"# {name}"), p,
                nbformat.v4.new_code_cell(BODY.format(name=name, fail_expr=fail_expr, value_expr=value_expr))]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, folder / f"{name}.ipynb")


@pytest.fixture()
def dummy(tmp_path):
    nbs = tmp_path / "nbs"
    nbs.mkdir()
    _nb(nbs, "01_first", 'run_dir = ""\nseed = 0\nx = 1', "False", "x * 10 + seed")
    _nb(nbs, "02_second", 'run_dir = ""\ny = 2\nexplode = False', "explode", "y * 100")
    _nb(nbs, "03_third", 'run_dir = ""\nseed = 0', "False", "seed - 1")
    profile = {"name": "dummy", "description": "three dummy notebooks", "data": {},
               "parameters": {"seed": 3, "x": 4, "y": 5, "explode": False}}
    return nbs, profile, tmp_path / "run"


def _run(nbs, profile, out, sets=(), **kw):
    kw.setdefault("code_key", "pinned")  # other engineers edit the library while tests run
    logs: list[str] = []
    prof = plan.apply_overrides(profile, sets)
    rc = runner.run_study(prof, out, notebooks_dir=nbs, log=logs.append, **kw)
    return rc, "\n".join(logs)


def test_overrides_parse_yaml_scalars_and_reject_unknown_keys():
    p = {"parameters": {"steps": 10, "lr": 0.1, "name": "a", "ks": [2, 3]}, "data": {"subsets": {"A": 4}}}
    q = plan.apply_overrides(p, ["steps=20", "lr=1e-3", "name=b", "ks=[4, 5]", "data.subsets.A=7"])
    assert q["parameters"] == {"steps": 20, "lr": 1e-3, "name": "b", "ks": [4, 5]}
    assert q["data"]["subsets"]["A"] == 7 and p["parameters"]["steps"] == 10
    with pytest.raises(OffroadError, match="unknown key 'stepz'"):
        plan.apply_overrides(p, ["stepz=3"])
    with pytest.raises(OffroadError, match="expected key=value"):
        plan.apply_overrides(p, ["steps"])


@pytest.mark.parametrize("name", plan.PROFILES)
def test_profiles_load_and_cover_the_notebook_parameters(name):
    prof = plan.load_profile(name)
    assert prof["name"] == name
    if name == "real":  # real camera-only frames, not synthetic subsets
        assert prof["data"]["source"] == "real" and prof["parameters"]["recipe"] == "real"
    else:
        assert set(prof["data"]["subsets"]) == {"A", "B", "C"} and prof["parameters"]["recipe"] == ""
    for nb in sorted(plan.DEFAULT_NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        declared = set(plan.notebook_parameters(nb)) - set(plan.INJECTED)
        missing = declared - set(prof["parameters"])
        assert not missing, f"{nb.name} declares parameters the {name} profile lacks: {missing}"


def test_paper_profile_has_the_papers_settings():
    p = plan.load_profile("paper")["parameters"]
    assert p["input_size"] == 224 and p["n_neg"] == 16 and p["K"] == 6 and p["stride"] == 3
    assert plan.load_profile("paper")["data"]["train_frames"] == {"A": 50, "B": 100, "C": 80}


def test_run_resume_and_change(dummy):
    nbs, profile, out = dummy
    rc, log = _run(nbs, profile, out)
    assert rc == 0, log
    run = RunDir(out)
    merged = json.loads(run.metrics.read_text())
    assert merged == {"01_first": {"value": 43, "seen": 0}, "02_second": {"value": 500, "seen": 1},
                      "03_third": {"value": 2, "seen": 2}}
    for n in merged:
        assert run.notebook(n).is_file() and "running ..." in log and f"{n}: ok" in log
    cfg = yaml.safe_load(run.config.read_text())
    assert cfg["parameters"]["seed"] == 3 and cfg["seeds"]["parameters"] == 3
    prov = json.loads(run.provenance.read_text())
    assert {"torch", "numpy", "papermill"} <= set(prov["packages"]) and "commit" in prov["git"]
    html = run.report.read_text()
    assert "01_first" in html and "03_third" in html and "Headline results" in html and "import json" not in html

    mtimes = {n: run.notebook(n).stat().st_mtime_ns for n in merged}
    rc, log = _run(nbs, profile, out, resume=True)
    assert rc == 0 and log.count("unchanged, skipped") == 3, log
    assert all(run.notebook(n).stat().st_mtime_ns == t for n, t in mtimes.items())

    rc, log = _run(nbs, profile, out, sets=["y=7"], resume=True)
    assert rc == 0, log
    assert "01_first: unchanged, skipped" in log and "02_second: ok" in log and "03_third: ok" in log
    assert json.loads(run.metrics.read_text())["02_second"]["value"] == 700

    rc, log = _run(nbs, profile, out, sets=["y=7"], only=["03"])
    assert rc == 0 and "03_third: ok" in log and "02_second" not in log.replace("03_third", "")

    rc, log = _run(nbs, profile, out, sets=["y=7"], resume=True, code_key="library changed")
    assert rc == 0 and "unchanged" not in log and log.count(": ok (") == 3

    # a failure after a good run: the failed and later notebooks' old numbers are not merged
    rc, log = _run(nbs, profile, out, sets=["y=7", "explode=true"], resume=True)
    state = run.read_state()
    assert rc == 1 and state["02_second"]["status"] == "failed" and state["03_third"]["status"] == "stale"
    assert list(json.loads(run.metrics.read_text())) == ["01_first"] and not run.metrics_file("02_second").exists()
    rc, log = _run(nbs, profile, out, sets=["y=7"], resume=True)
    assert rc == 0 and "01_first: unchanged" in log and "02_second: ok" in log and "03_third: ok" in log


def test_failing_notebook_stops_the_run_and_keeps_earlier_outputs(dummy):
    nbs, profile, out = dummy
    rc, log = _run(nbs, profile, out, sets=["explode=true"])
    assert rc == 1
    assert "02_second: FAILED" in log and "ValueError: boom in 02_second" in log
    assert "Traceback" not in log and "03_third" not in log
    run = RunDir(out)
    assert run.notebook("01_first").is_file() and run.metrics_file("01_first").is_file()
    assert not run.notebook("03_third").exists()
    state = run.read_state()
    assert state["01_first"]["status"] == "ok" and state["02_second"]["status"] == "failed"
    assert list(json.loads(run.metrics.read_text())) == ["01_first"]
    # the fix: resume reruns only the failed notebook and the rest
    rc, log = _run(nbs, profile, out, resume=True)
    assert rc == 0 and "01_first: unchanged" in log and "02_second: ok" in log and "03_third: ok" in log


def test_cli_names_the_failing_notebook_and_exits_1(dummy, tmp_path, capsys):
    nbs, profile, out = dummy
    prof_file = tmp_path / "dummy.yaml"
    prof_file.write_text(yaml.safe_dump(profile))
    rc = main(["study", "--profile", str(prof_file), "--out", str(out), "--notebooks", str(nbs),
               "--set", "explode=1", "--no-report"])
    cap = capsys.readouterr()
    assert rc == 1 and "02_second: FAILED" in cap.out and "boom in 02_second" in cap.out
    rc = main(["study", "--profile", str(prof_file), "--out", str(out), "--notebooks", str(nbs), "--set", "nope=1"])
    cap = capsys.readouterr()
    assert rc == 1 and "unknown key 'nope'" in cap.err and "Traceback" not in cap.err


def test_parameters_cell_must_hold_plain_values(tmp_path):
    _nb(tmp_path, "01_bad", 'run_dir = ""\nsteps = 2 * 3', "False", "1")
    with pytest.raises(OffroadError, match="'steps' is not a plain value"):
        plan.notebook_parameters(tmp_path / "01_bad.ipynb")


def test_check_metrics_flags_missing_and_nan():
    merged = {"02_training": {k: 1.0 for k in runner.EXPECTED_METRICS["02_training"]}}
    assert runner.check_metrics(merged, ["02_training"]) == []
    merged["02_training"]["final_loss"] = math.nan
    del merged["02_training"]["steps"]
    assert runner.check_metrics(merged, ["02_training"]) == ["02_training: final_loss", "02_training: steps"]


# --- the real notebooks, tiny profile ------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One full tiny study (data generation included): the run folder, the data folder, the log."""
    if not any(plan.DEFAULT_NOTEBOOKS.glob("0[1-8]_*.ipynb")):
        pytest.skip("no study notebooks in notebooks/")
    base = tmp_path_factory.mktemp("tiny")
    logs: list[str] = []
    prof = plan.load_profile("tiny")
    rc = runner.run_study(prof, base / "run", data_dir=base / "data", log=logs.append)
    return rc, base, "\n".join(logs)


def test_tiny_study_runs_every_notebook_and_writes_every_metric(tiny_run):
    rc, base, log = tiny_run
    assert rc == 0, log
    run = RunDir(base / "run")
    names = [p.stem for p in plan.discover_notebooks(plan.DEFAULT_NOTEBOOKS)]
    state = run.read_state()
    for n in names:
        assert state[n]["status"] == "ok" and run.notebook(n).is_file(), n
        nb = nbformat.read(run.notebook(n), as_version=4)
        assert not any(o.get("output_type") == "error" for c in nb.cells for o in c.get("outputs", []))
    merged = json.loads(run.metrics.read_text())
    assert set(merged) == set(names)
    assert runner.check_metrics(merged, names) == []
    m = merged
    a = m["01_annotations"]
    assert a["n_train_frames"] == 3 and a["n_same_drive_frames"] == 2 and a["n_new_drive_frames"] >= 2
    assert a["n_val_frames"] >= 2
    prof = plan.load_profile("tiny")["parameters"]
    tr = m["02_training"]
    assert tr["steps"] == prof["steps"] and tr["seeds"] == prof["seeds"] and len(tr["final_loss_per_seed"]) == 2
    for s in prof["seeds"][1:]:
        assert (run.root / "models" / f"seed{s}" / "model.safetensors").is_file()
        assert (run.root / "clusters" / f"seed{s}.npz").is_file()
    # orderings training must produce (they fail for an encoder that does not learn)
    assert tr["final_loss"] < min(tr["first_loss"], tr["chance_loss"])
    assert tr["query_pos_sim"] > tr["query_neg_sim"]
    c3 = m["03_clustering"]
    new = c3["subsets"]["A"]["new_drive"]
    assert new["accuracy"]["n"] == 2 and len(new["accuracy"]["values"]) == 2 and new["accuracy"]["std"] >= 0
    # No accuracy ordering here: at the tiny profile's size (3 training frames of 160x96, 40 steps of 8 queries)
    # the held-out scores do not separate the trained encoder from its random init. On an AMD EPYC, A's three
    # held-out sets (val, same drive, new drive) pooled gave ARI 0.524 against the random-init 0.519 at 40 steps,
    # and 0.429 at 80. Its training-anchor accuracy (0.820, then 0.802) straddled the random init's new-drive
    # accuracy (0.809). The margins asserted here before held on the Xeon that wrote them. Learning is checked by the
    # loss and similarity orderings above and, on a new drive with a margin, by tests/test_learning.py.
    held = ("val", "same_drive", "new_drive")
    for es in held:
        for sc in (c3["subsets"]["A"][es]["ari"]["mean"], c3["random_init"]["A"][es]["ari"]):
            assert -1.0 <= sc <= 1.0, (es, sc)
    assert 0.0 < c3["anchor_accuracy_train"] <= 1.0
    assert set(c3["subsets"]["B"]) == {"val", "same_drive", "new_drive"} and c3["k_sweep"]["split"] == "val"
    assert c3["new_drive_world_seeds"] == {"A": [2], "B": [2], "C": [2]} and c3["val_world_seeds"]["A"] == [1]
    assert 0.0 <= c3["anchor_accuracy_test"] <= 1.0
    px = m["04_segmentation"]["subsets"]
    assert set(px) == {"A", "B", "C"} and 0.0 <= px["A"]["new_drive"]["miou"]["mean"] <= 1.0
    assert m["04_segmentation"]["frames_drive"] == "new_drive"
    x = m["07_cross_scene"]
    assert x["seeds"] == plan.load_profile("tiny")["parameters"]["cross_seeds"]
    for r, iv in x["intervals"].items():
        assert iv["accuracy"]["lo"] <= iv["accuracy"]["mean"] <= iv["accuracy"]["hi"], r
    assert 0.0 <= m["04_segmentation"]["miou"] <= 1.0 and 0.0 <= m["06_mapping"]["map_accuracy_lidar"] <= 1.0
    seg = m["04_segmentation"]  # the fast path is a distilled student, compared with the exact path
    assert seg["path"] == "student" and seg["distill_steps"] == plan.load_profile("tiny")["parameters"]["distill_steps"]
    assert 0.0 <= seg["fast_exact_agreement"] <= 1.0 and 0.0 <= seg["exact"]["miou"] <= 1.0
    assert (run.root / "student" / "student.safetensors").is_file()
    c = m["06_mapping"]["counts"]["lidar"]
    assert c["n_in"] == c["invalid"] + c["behind"] + c["outside"] + c["unsegmented"] + c["labelled"]
    for f in ("bev_flat_labels.png", "bev_lidar_counts.npz", "bev_lidar_points.ply"):
        assert (run.root / "map" / f).is_file(), f
    html = run.report.read_text()
    assert all(n in html for n in names) and html.count("<img") >= 5
    cfg = yaml.safe_load(run.config.read_text())
    assert cfg["profile"] == "tiny" and cfg["parameters"]["K"] == plan.load_profile("tiny")["parameters"]["K"]
    prov = json.loads(run.provenance.read_text())
    assert len(prov["manifests"]) == 3 and all(len(h) == 64 for h in prov["manifests"].values())


REPRS = re.compile(r"PosixPath\(|WindowsPath\(|<Figure size|\b[A-Z]\w*(Config|Result)\(\w+=|^\{'\w+': ", re.M)


def shown_text(output) -> str:
    """The text a reader sees of one notebook output (text/plain only when nothing richer is there)."""
    if output.get("output_type") == "stream":
        return output.get("text", "")
    data = output.get("data", {})
    rich = [k for k in data if k != "text/plain"]
    return "".join(str(data[k]) for k in rich if k.startswith("text/")) if rich else str(data.get("text/plain", ""))


def test_tiny_notebooks_show_no_reprs_and_end_with_try_this(tiny_run):
    rc, base, _ = tiny_run
    assert rc == 0
    run = RunDir(base / "run")
    for n in [p.stem for p in plan.discover_notebooks(plan.DEFAULT_NOTEBOOKS)]:
        nb = nbformat.read(run.notebook(n), as_version=4)
        for i, c in enumerate(nb.cells):
            for o in c.get("outputs", []):
                hit = REPRS.search(shown_text(o))
                assert hit is None, f"{n} cell {i} shows a repr: {shown_text(o)[max(0, hit.start() - 40):hit.end() + 60]!r}"
        assert nb.cells[-1].cell_type == "markdown" and "Try this" in nb.cells[-1].source


def test_tiny_report_is_built_and_every_table_and_figure_is_there(tiny_run):
    from test_report import check_page

    rc, base, _ = tiny_run
    assert rc == 0
    run = RunDir(base / "run")
    text = run.report.read_text()
    page = check_page(text, run.root)
    names = [p.stem for p in plan.discover_notebooks(plan.DEFAULT_NOTEBOOKS)]
    assert {f"nb-{n[:2]}" for n in names} <= page.ids and page.tags.count("table") >= 4
    assert text.count("<table class='results") >= 2 and "Headline results" in text and "random-init" in text
    thumbs = [s for s in page.imgs if s.startswith("data:")]
    figs = sorted(run.figures.glob("*.png"))
    assert len(figs) >= 8 and len(thumbs) >= len(names)  # thumbnails plus the notebooks' figures
    assert run.report.stat().st_size < 3e6, f"report of the tiny run is {run.report.stat().st_size / 1e6:.1f} MB"
    readme = (run.root / "README.md").read_text()
    assert "not described" not in readme, readme
    for p in run.root.iterdir():
        assert p.name in readme, f"README.md does not list {p.name}"


def test_tiny_metrics_follow_the_documented_schema(tiny_run):
    from offroadlib.study import schema

    rc, base, _ = tiny_run
    assert rc == 0
    merged = json.loads(RunDir(base / "run").metrics.read_text())
    names = [p.stem for p in plan.discover_notebooks(plan.DEFAULT_NOTEBOOKS)]
    assert schema.check(merged, names) == []


def test_tiny_rerun_is_deterministic_and_a_failing_notebook_is_named(tiny_run):
    rc, base, _ = tiny_run
    assert rc == 0
    first = json.loads(RunDir(base / "run").metrics.read_text())
    logs: list[str] = []
    prof = plan.apply_overrides(plan.load_profile("tiny"), ["K=1"])  # 02 ignores K; 03 must reject it
    rc = runner.run_study(prof, base / "rerun", data_dir=base / "data", only=["02", "03"], log=logs.append,
                          report=False)
    log = "\n".join(logs)
    assert rc == 1 and "03_clustering: FAILED" in log and "k must be >= 2 clusters, got 1" in log
    assert "Traceback" not in log
    run = RunDir(base / "rerun")
    assert run.notebook("02_training").is_file() and (run.root / "model" / "model.safetensors").is_file()
    again = json.loads(run.metrics.read_text())
    assert set(again) == {"02_training"}  # the failed notebook wrote nothing
    a = {k: v for k, v in again["02_training"].items() if "seconds" not in k}
    b = {k: v for k, v in first["02_training"].items() if "seconds" not in k}
    assert a == b  # same profile, same seeds: the same losses and similarities on CPU


def test_paper_profile_starts_on_cpu(tmp_path, tiny_run):
    _, base, _ = tiny_run
    prof = plan.apply_overrides(plan.load_profile("paper"), ["steps=2", "batch_size=2", "seeds=[0]"])
    manifests = sorted((base / "data").glob("*/manifest.yaml"))
    logs: list[str] = []
    rc = runner.run_study(prof, tmp_path / "paper", manifests=manifests, only=["01", "02"], log=logs.append,
                          report=False)
    assert rc == 0, "\n".join(logs)
    m = json.loads((tmp_path / "paper" / "metrics.json").read_text())
    assert m["02_training"]["steps"] == 2 and math.isfinite(m["02_training"]["final_loss"])
    model_json = json.loads((tmp_path / "paper" / "model" / "model.json").read_text())
    assert model_json["config"]["input_size"] == 224 and model_json["config"]["n_neg"] == 16


def test_user_manifest_without_splits_is_split_or_refused_in_one_sentence(tmp_path, tiny_run, capsys):
    """A user's manifest without splits: split by time with a gap (printed); one annotated frame: one
    error line, no traceback, nothing scored."""
    from offroadlib.data.manifest import load_manifest, save_manifest
    from offroadlib.study import pipeline

    _, base, _ = tiny_run
    m = load_manifest(base / "data" / "A" / "manifest.yaml")
    train_drive = [f.model_copy(update={"split": None}) for f in m.frames if f.sequence == m.frames[0].sequence]
    # every frame annotated (the tiny drive has 5 annotated frames, too few for the default cut gaps
    # of 2 annotated frames each): the split plan, not the anchors, is what this part checks
    boxes = next(f.anchors for f in train_drive if f.anchors)
    dense = [f if f.anchors else f.model_copy(update={"anchors": boxes}) for f in train_drive]
    save_manifest(m.model_copy(update={"frames": dense}), base / "data" / "A" / "nosplit.yaml")
    logs: list[str] = []
    (split,) = pipeline.load_manifests([base / "data" / "A" / "nosplit.yaml"], log=logs.append)
    assert "split by time" in logs[0]
    order = sorted(split.frames, key=lambda f: f.timestamp)
    kinds = [f.split for f in order]
    assert set(kinds) == {"train", "val", "test"} and kinds == sorted(kinds, key=["train", "val", "test"].index)
    t_train = max(f.timestamp for f in order if f.split == "train")
    t_test = min(f.timestamp for f in order if f.split == "test")
    assert len(split.frames) < len(train_drive) and t_test > t_train  # gap frames dropped, test after train
    one = [f if f.id == next(g.id for g in train_drive if g.anchors) else f.model_copy(update={"anchors": []})
           for f in train_drive]
    save_manifest(m.model_copy(update={"frames": one}), base / "data" / "A" / "one.yaml")
    rc = main(["study", "--profile", "tiny", "--manifest", str(base / "data" / "A" / "one.yaml"),
               "--out", str(tmp_path / "one")])
    err = capsys.readouterr().err
    assert rc != 0 and "too few to split" in err and "Traceback" not in err and err.count("error:") == 1
    assert not (tmp_path / "one" / "metrics.json").exists()


# --- cross-scene table and its summary (no training) ---------------------------------------------
def _fake_result(mean_other: dict[str, float], half_width: float = 0.005):
    from offroadlib.study import cross_scene as cs

    res = cs.CrossSceneResult(["A", "B", "C"], list(mean_other), [2, 3])
    for r, v in mean_other.items():
        res.scores[r] = {(t, e): {"accuracy": 0.99 if t == e else v, "ari": 0.5, "nmi": 0.5, "miou": 0.3}
                         for t, e in cs.columns(["A", "B", "C"])}
        res.intervals[r] = {"accuracy": {"mean": v, "lo": v - half_width, "hi": v + half_width}}
    return res


def test_cross_scene_table_layout_and_paper_means():
    from offroadlib.study import cross_scene as cs

    rows, cols, v = cs.paper_table()
    assert cols[:3] == ["A->A", "A->B", "A->C"] and cols[3:6] == ["B->B", "B->A", "B->C"] and cols[-1] == "mean other"
    off = [i for i, c in enumerate(cols[:-1]) if c[0] != c[-1]]
    np.testing.assert_allclose(v[:, off].mean(1), v[:, -1], atol=1e-4)  # the paper's mean column is that mean
    res = _fake_result({"base": 0.8, "BG256": 0.9})
    rows, cols, v = cs.table(res)
    assert rows == ["base", "BG256"] and v.shape == (2, 10)
    np.testing.assert_allclose(v[:, -1], [0.8, 0.9])
    assert "| BG256 | 0.9900 | 0.9000" in cs.markdown_table(rows, cols, v)


def test_cross_scene_summary_reads_the_intervals_not_the_means():
    from offroadlib.study import cross_scene as cs

    means = {"base": 0.80, "base_DA": 0.82, "BG192": 0.85, "BG256": 0.86, "BG320": 0.84, "random_init": 0.7,
             "handcrafted": 0.75}
    good = cs.summary(_fake_result(means))
    assert "BG192 0.8500 (higher)" in good and "as in the paper" in good
    assert "by +0.0200 (higher" in good and "above random_init (0.7000) with separated intervals: base, base_DA" in good
    wide = cs.summary(_fake_result(means, half_width=0.05))  # same means, overlapping intervals: no claim
    assert "as in the paper" not in wide and "(no separable difference)" in wide and "(higher)" not in wide
    bad = cs.summary(_fake_result({"base": 0.80, "base_DA": 0.90, "BG192": 0.85, "BG256": 0.86, "BG320": 0.84}))
    assert "BG256 0.8600 (lower)" in bad and "as in the paper" not in bad
    res = _fake_result(means)
    res.seeds = [0, 1]
    text = cs.ranking_text(res)
    assert "BG256 > BG320" in text and "BG256 > base" in text and "seeds [0, 1]" in text
    assert "BG256 > BG192" not in text  # 0.86 vs 0.85 with +-0.005: the intervals touch, no order
