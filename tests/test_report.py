"""The report: metrics read tolerantly (one seed or many), the front page's tables and findings, the
page (one stylesheet, table of contents, compressed images), ``study --report-only`` and the run
folder's README.md. No study is run here; tests/test_study.py checks the tiny run's real report."""
from __future__ import annotations

import base64
import io
import json
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import numpy as np
import pytest
import yaml
from PIL import Image

from offroadlib.cli import main
from offroadlib.study import findings, frontpage, readout, report
from offroadlib.study.rundir import RunDir, describe


class Page(HTMLParser):
    """Collects tags, ids, links, images and the text of an HTML page."""

    def __init__(self, text: str):
        super().__init__()
        self.tags, self.ids, self.links, self.imgs, self.text = [], set(), [], [], []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "a" and a.get("href", "").startswith("#"):
            self.links.append(a["href"][1:])
        if tag == "img":
            self.imgs.append(a.get("src", ""))

    def handle_data(self, data):
        self.text.append(data)


def check_page(text: str, root: Path) -> Page:
    """What every report page must satisfy: parses, one stylesheet, anchors resolve, every image exists."""
    page = Page(text)
    assert page.tags.count("style") == 1 and "link" not in page.tags and "script" not in page.tags
    assert {"headline", "real", "findings", "table2", "figures", "status"} <= page.ids
    missing = [l for l in page.links if l not in page.ids]
    assert not missing, f"table-of-contents links without a target: {missing}"
    for src in page.imgs:
        if src.startswith("data:image/png;base64,"):
            Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).verify()
        else:
            assert (root / src).is_file(), f"the page references {src}, which does not exist"
    assert "PosixPath(" not in text and "{'" not in "".join(page.text)
    return page


ONE_SEED = {
    "03_clustering": {"anchor_accuracy_test": 0.96, "anchor_accuracy_other": 0.90,
                      "scores": {"train": {"ari": 0.99}, "A": {"ari": 0.9}, "B": {"ari": 0.8}, "C": {"ari": 0.6}}},
    "04_segmentation": {"miou": 0.53, "methods": {"ours": {"miou": 0.53}, "random_init": {"miou": 0.18},
                                                  "handcrafted": {"miou": 0.23}}, "n_frames": 6},
    "06_mapping": {"map_accuracy_lidar": 0.82, "map_accuracy_flat": 0.73},
    "08_real_data": {"available": 1, "rugd_trained.rugd_test.accuracy": 0.75, "rugd_trained.rugd_test.miou": 0.18,
                     "handcrafted.rugd_test.miou": 0.14, "rugd_trained.rellis.miou": 0.17,
                     "rugd_trained.rellis.n_frames": 1, "handcrafted.rellis.miou": 0.24},
}
CONFIG = {"profile": "quick", "data": {"subsets": {"A": 30, "B": 30, "C": 30}, "width": 320, "height": 180,
                                       "train_frames": {"A": 8, "B": 10, "C": 10}, "test_frames": {"A": 6, "B": 6, "C": 6}},
          "parameters": {"seed": 0, "K": 6, "steps": 1500}, "notebooks": ["03_clustering", "04_segmentation"]}


def test_values_read_one_seed_and_summaries_over_seeds():
    assert readout.value(0.5) == readout.Val(0.5)
    v = readout.value({"mean": 0.8, "std": 0.05, "n": 3})
    assert (v.kind, v.n, round(v.lo, 3), round(v.hi, 3)) == ("sd", 3, 0.75, 0.85)
    v = readout.value({"mean": 0.8, "ci_low": 0.7, "ci_high": 0.9})
    assert v.kind == "ci" and (v.lo, v.hi) == (0.7, 0.9)
    assert readout.value({"mean": 0.8, "min": 0.7, "max": 0.85, "n": 2}).kind == "range"
    assert readout.value(None) is None and readout.value({"note": "x"}) is None and readout.value(True) is None
    assert readout.separated(readout.Val(0.9, 0.88, 0.92, 3, "sd"), readout.Val(0.5, 0.4, 0.6, 3, "sd")) is True
    assert readout.separated(readout.Val(0.9), readout.Val(0.5)) is None


def test_headline_rows_name_what_and_where_and_skip_what_is_absent():
    rows = readout.headline_rows(ONE_SEED, CONFIG)
    r = {(x.metric, x.on.split(" (")[-1]): x for x in rows}
    same = r[("anchor accuracy R", "same drive)")]
    assert same.values["ours"].mean == 0.96 and same.values["random_init"] is None
    assert "held-out frames of the training drive A" in same.on and "Rand index" in same.unit
    ari_other = next(x for x in rows if x.metric == "anchor ARI" and "cross-scene" in x.on)
    assert ari_other.values["ours"].mean == pytest.approx(0.7)  # mean over B and C, not train or A
    miou = next(x for x in rows if x.metric == "pixel mIoU")
    assert miou.values["handcrafted"].mean == 0.23 and "6 test frames of A" in miou.on
    assert not any("new drive" in x.on for x in rows)  # not measured in this layout: no row
    assert readout.headline_rows({}, CONFIG) == []


SEEDS = {  # the layout of per-seed summaries (issue 13): {subset: {drive: {metric: summary}}}
    "03_clustering": {"seeds": [0, 1, 2], "subsets": {
        s: {d: {"accuracy": {"mean": m, "std": 0.01, "min": m - 0.01, "max": m + 0.01, "n": 3,
                             "values": [m - 0.01, m, m + 0.01]}} for d, m in (("same_drive", 0.97), ("new_drive", 0.9))}
        for s in "ABC"}},
    "04_segmentation": {"frames_drive": "new_drive", "methods": {"ours": {"miou": 0.5}, "handcrafted": {"miou": 0.3}},
                        "subsets": {"A": {"new_drive": {"miou": {"mean": 0.45, "std": 0.05, "n": 3}}}}},
}


def test_headline_reads_the_per_seed_layout_same_drive_new_drive_cross_scene():
    rows = readout.headline_rows(SEEDS, CONFIG)
    got = {(x.metric, x.on.split("(")[-1]): x.values["ours"] for x in rows}
    assert got[("anchor accuracy R", "same drive)")].mean == 0.97 and got[("anchor accuracy R", "new drive)")].n == 3
    cross = got[("anchor accuracy R", "cross-scene)")]  # B and C averaged per seed: the spread survives
    assert cross.mean == pytest.approx(0.9) and cross.kind == "sd" and cross.hi - cross.lo == pytest.approx(0.02)
    assert got[("pixel mIoU", "new drive)")].kind == "sd"
    seg = next(x for x in rows if x.metric == "pixel mIoU" and "beside the baselines" in x.on)
    assert "new drive" in seg.on and seg.values["handcrafted"].mean == 0.3
    own = {"03_clustering": {"anchor_accuracy_test": 0.5, "subsets": {"gd": SEEDS["03_clustering"]["subsets"]["A"]}}}
    rows = readout.headline_rows(own, CONFIG)  # a user's manifest: subsets named from the metrics, not the profile
    assert [x.values["ours"].mean for x in rows if x.on.endswith("(same drive)")] == [0.97]
    assert all(x.values["ours"].mean != 0.5 for x in rows)  # the one-seed key means another set in this layout
    shows, not_shows = findings.findings(SEEDS, CONFIG)
    assert any("same drive 0.970 vs a new drive 0.900 (+0.070; the intervals over 3 seeds separate)" in s for s in shows)
    assert not any("one seed" in s for s in not_shows)


def test_front_page_reads_baselines_maps_and_table2_intervals_of_the_per_seed_layout():
    m = json.loads(json.dumps(SEEDS))
    m["03_clustering"]["random_init"] = {s: {"same_drive": {"accuracy": 0.6}, "new_drive": {"accuracy": 0.55}} for s in "ABC"}
    m["06_mapping"] = {"drive": "new_drive", "over_seeds": {"lidar": {"accuracy": {"mean": 0.8, "std": 0.02, "n": 3}}}}
    m["07_cross_scene"] = {"seeds": [0, 1], "intervals": {"BG256": {"accuracy": {"mean": 0.82, "lo": 0.8, "hi": 0.84}},
                                                          "base_DA": {"accuracy": {"mean": 0.81, "lo": 0.78, "hi": 0.83}}},
                           "result": {"subsets": ["A", "B", "C"], "rows": ["base_DA", "BG256"], "scores": {
                               r: {f"{t}->{e}": {"accuracy": 0.8, "accuracy_std": 0.01} for t in "ABC" for e in "ABC"}
                               for r in ("BG256", "base_DA")}}}
    rows = {(x.metric, x.on.split("(")[-1]): x for x in readout.headline_rows(m, CONFIG)}
    assert rows[("anchor accuracy R", "cross-scene)")].values["random_init"].mean == pytest.approx(0.55)
    lidar = next(x for x in rows.values() if x.metric == "BEV map accuracy")
    assert lidar.on.startswith("new drive") and lidar.values["ours"].kind == "sd"
    t2 = frontpage.table2(m)
    assert t2.index("base_DA") < t2.index("BG256") and "&plusmn;0.010" in t2 and "[0.800, 0.840]" in t2
    assert "standard deviation over 2 seeds" in t2 and "95% bootstrap interval" in t2
    shows, _ = findings.findings(m, CONFIG)
    assert any("BG256 0.820 vs base_DA 0.810 (+0.010; the 95% intervals overlap: not a separation)" in s for s in shows)


def test_findings_flag_differences_inside_the_seed_spread():
    seeds = {"04_segmentation": {"methods": {"ours": {"miou": {"mean": 0.30, "std": 0.05, "n": 3}},
                                             "handcrafted": {"miou": {"mean": 0.27, "std": 0.02, "n": 3}}}},
             "03_clustering": {"anchor_accuracy_test": {"mean": 0.95, "values": [0.94, 0.95, 0.96]}}}
    shows, not_shows = findings.findings(seeds, dict(CONFIG, parameters={"seeds": [0, 1, 2]}))
    text = " ".join(shows)
    assert "ours 0.300 vs hand-made Lab + LBP 0.270 (+0.030; inside the spread over seeds: not a separation)" in text
    assert not any("one seed" in s for s in not_shows)
    seeds["04_segmentation"]["methods"]["ours"]["miou"] = {"mean": 0.60, "std": 0.05, "n": 3}
    shows, _ = findings.findings(seeds, dict(CONFIG, parameters={"seeds": [0, 1, 2]}))
    assert any("the intervals over 3 seeds separate" in s for s in shows)
    shows, not_shows = findings.findings(ONE_SEED, CONFIG)
    assert any("this run used one seed" in s for s in not_shows)
    assert any("on RELLIS-3D in general: scored on 1 frame." in s for s in not_shows)
    assert any(s.startswith("Real frames, RUGD, held-out sequences, pixel mIoU: trained on RUGD 0.180 vs") for s in shows)


def test_front_page_tables_carry_units_spread_and_the_papers_values():
    m = dict(ONE_SEED, **{"07_cross_scene": {"steps_per_variant": 200, "mean_other_BG256": 0.82, "result": {
        "subsets": ["A", "B", "C"], "scores": {"BG256": {f"{t}->{e}": {"accuracy": 0.99 if t == e else 0.82}
                                                         for t in "ABC" for e in "ABC"}}}}})
    html = frontpage.front_page({"name": "quick"}, CONFIG, m, {"git": {"commit": "abc"}}, {}, {}, ["03_clustering"], {})
    assert "0.960" in html and "not measured" in html and "One seed: no spread" in html
    assert "paper 0.999" in html and "paper 0.893" in html  # BG256 A->A and mean other, Table II
    assert "RUGD, held-out sequences" in html and "RELLIS-3D" in html
    assert "setting" in html and "320 &times; 180 px" in html and "200 steps" in html
    summary = {**ONE_SEED, "03_clustering": {"anchor_accuracy_test": {"mean": 0.95, "std": 0.01, "n": 3}}}
    table = frontpage.headline_table(summary, CONFIG)
    assert "&plusmn;0.010" in table and "&plusmn; standard deviation over 3 seeds" in table
    assert "did not run" in frontpage.real_table({}) and "absent" in frontpage.real_table({"08_real_data": {"available": 0}})


def _png(path: Path, width: int = 1600) -> None:
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (300, width, 3), dtype=np.uint8)).save(path)


@pytest.fixture()
def run_folder(tmp_path):
    run = RunDir(tmp_path / "run")
    (run.root / "figures").mkdir(parents=True)
    (run.root / "notebooks").mkdir()
    _png(run.figures / "04_segmentations.png")
    nb = nbformat.v4.new_notebook()
    buf = io.BytesIO()
    _png(tmp_path / "inline.png")
    out = nbformat.v4.new_output("display_data", data={"image/png": base64.b64encode((tmp_path / "inline.png").read_bytes()).decode(),
                                                       "text/plain": "<Figure size 1600x300 with 1 Axes>"})
    warn = nbformat.v4.new_output("stream", name="stderr", text="UserWarning: noise")
    code = nbformat.v4.new_code_cell("fig", outputs=[out, warn])
    nb.cells = [nbformat.v4.new_markdown_cell("# 04 Segmentation of held-out frames\n\nText."), code]
    nbformat.write(nb, run.notebook("04_segmentation"))
    run.config.write_text(yaml.safe_dump(dict(CONFIG, notebooks=["04_segmentation"])))
    run.metrics.write_text(json.dumps(ONE_SEED))
    run.write_state({"04_segmentation": {"status": "ok", "seconds": 12.0}})
    return run


def test_report_only_rebuilds_a_light_page_from_a_run_folder(run_folder, capsys):
    assert main(["study", "--report-only", "--out", str(run_folder.root)]) == 0
    assert "report:" in capsys.readouterr().out
    text = run_folder.report.read_text()
    page = check_page(text, run_folder.root)
    assert "nb-04" in page.ids and "04 Segmentation of held-out frames" in text
    assert "UserWarning" not in text and "<Figure size" not in text  # stderr and reprs stay out
    inline = [s for s in page.imgs if s.startswith("data:")]
    sizes = [Image.open(io.BytesIO(base64.b64decode(s.split(",", 1)[1]))).size for s in inline]
    assert (report.MAX_WIDTH, 206) in sizes and (report.THUMB_WIDTH, 79) in sizes  # downscaled, kept aspect
    readme = (run_folder.root / "README.md").read_text()
    for f in ("report.html", "metrics.json", "config.yaml", "state.json", "figures/04_segmentations.png",
              "notebooks/04_segmentation.ipynb", "README.md"):
        assert f"`{f}`" in readme, f
    assert "not described" not in readme


def test_report_only_refuses_a_folder_that_is_no_run(tmp_path, capsys):
    assert main(["study", "--report-only", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error:") and "not a run folder" in err and "Traceback" not in err


def test_compression_shrinks_figures_and_keeps_small_ones():
    import matplotlib.pyplot as plt
    from scipy.ndimage import gaussian_filter

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.imshow(gaussian_filter(np.random.default_rng(0).random((120, 320, 3)), (2, 2, 0)))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    small = report.compress_png(buf.getvalue())
    assert len(small) < 0.6 * len(buf.getvalue()) and Image.open(io.BytesIO(small)).mode == "P"
    flat = io.BytesIO()
    Image.new("RGB", (40, 20), (255, 255, 255)).save(flat, "PNG", optimize=True)
    assert len(report.compress_png(flat.getvalue())) <= len(flat.getvalue())  # never made larger


def test_every_run_folder_entry_is_described():
    for rel in ("model/model.safetensors", "clusters/centres.npz", "real/rugd/manifest.yaml", "notebooks/.02_x.running.ipynb"):
        assert describe(rel), rel
    assert describe("notebooks/.02_x.running.ipynb").startswith("a notebook being executed")
    assert describe("unknown.bin") is None
