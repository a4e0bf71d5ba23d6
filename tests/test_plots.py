"""Plot helpers: each returns a Figure whose artists carry the data given (checked, not just drawn)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from offroadlib import colors, plots  # noqa: E402

RNG = np.random.default_rng(0)
IMG = RNG.integers(0, 255, (40, 60, 3), dtype=np.uint8)


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _rects(ax):
    return [p for p in ax.patches if isinstance(p, Rectangle)]


def test_cluster_colors_distinct_and_colorize_marks_invalid():
    c = colors.cluster_palette(10)
    assert c.shape == (10, 3) and len({tuple(x) for x in c}) == 10
    lab = np.array([[0, 1, -1], [9, 10, 2]])
    rgb = colors.colorize(lab, c, invalid=(1, 2, 3), out_of_range="invalid")
    assert rgb[0, 0].tolist() == c[0].tolist() and rgb[1, 0].tolist() == c[9].tolist()
    assert rgb[0, 2].tolist() == [1, 2, 3] and rgb[1, 1].tolist() == [1, 2, 3]  # -1 and out of range


def test_anchors_figure_draws_one_box_per_anchor_in_label_colours():
    boxes = np.array([[1, 2, 5, 5], [10, 10, 8, 8], [30, 5, 6, 6]], float)
    labels = np.array([0, 1, 0])
    fig = plots.anchors_figure([IMG, IMG], [boxes, boxes[:1]], [labels, labels[:1]])
    r = _rects(fig.axes[0])
    assert len(r) == 3 and len(_rects(fig.axes[1])) == 1
    assert r[0].get_xy() == (1.0, 2.0) and r[1].get_width() == 8
    assert r[0].get_edgecolor() == r[2].get_edgecolor() != r[1].get_edgecolor()
    assert np.array_equal(fig.axes[0].images[0].get_array(), IMG)


def test_composition_figure_background_is_larger_and_centred():
    fig = plots.composition_figure(IMG, np.array([[20.0, 20.0], [40.0, 10.0]]), ["query", "negative"], 8, 32)
    r = _rects(fig.axes[0])
    assert len(r) == 4
    fg, bg = r[0], r[1]
    assert fg.get_width() == 8 and bg.get_width() == 32
    assert fg.get_x() + 4 == bg.get_x() + 16 == 20.0


def test_patches_figure_shows_both_halves():
    s = RNG.random((2, 3, 6, 8, 8))
    fig = plots.patches_figure(s, ["a", "b"], ["q", "p", "n"])
    arr = fig.axes[0].images[0].get_array()
    assert arr.shape == (8, 16, 3)
    np.testing.assert_allclose(arr[:, 8:], s[0, 0, 3:6].transpose(1, 2, 0))


def test_similarity_figure_colours_follow_the_similarity():
    boxes = np.array([[0, 0, 5, 5], [10, 0, 5, 5], [20, 0, 5, 5]], float)
    fig = plots.similarity_figure(IMG, boxes, np.array([1.0, -1.0, 0.0]), query=0)
    r = _rects(fig.axes[0])
    red, blue = r[0].get_facecolor(), r[1].get_facecolor()
    assert red[0] > 0.4 and red[2] < 0.1 and blue[2] > 0.4 and blue[0] < 0.1  # jet: +1 red, -1 blue
    assert r[0].get_linewidth() > r[1].get_linewidth() or r[0].get_edgecolor() != r[1].get_edgecolor()


def test_loss_and_sweep_figures_plot_the_values():
    fig = plots.loss_figure({"run": np.arange(30.0)}, smooth=10)
    raw, smooth = fig.axes[0].lines
    assert np.array_equal(raw.get_ydata(), np.arange(30.0))
    np.testing.assert_allclose(smooth.get_ydata()[0], 4.5)
    fig = plots.k_sweep_figure([2, 3, 4], {"A": [0.5, 0.7, 0.9], "B": [0.4, 0.6, 0.8]})
    assert [l.get_label() for l in fig.axes[0].lines] == ["A", "B"]
    assert list(fig.axes[0].lines[0].get_xdata()) == [2, 3, 4]


def test_segmentation_scores_maps_overlay_table():
    fig = plots.segmentation_figure([[IMG, IMG], [IMG, IMG]], ["a", "b"], ["f1", "f2"])
    assert len(fig.axes) == 4 and fig.axes[1].get_title() == "b"
    fig = plots.scores_figure({"ours": {"miou": 0.5, "acc": 0.8}, "base": {"miou": 0.2, "acc": 0.6}})
    heights = sorted(round(p.get_height(), 3) for p in fig.axes[0].patches)
    assert heights == [0.2, 0.5, 0.6, 0.8]
    conf = RNG.random((5, 6))
    fig = plots.maps_figure([("labels", IMG), ("conf", conf)], cols=2)
    assert np.array_equal(fig.axes[1].images[0].get_array(), conf) and len(fig.axes) == 3  # + colour bar
    vals = np.full((40, 60), np.nan)
    vals[30:, :] = 0.7
    fig = plots.overlay_figure(IMG, vals)
    over = fig.axes[0].images[1].get_array()
    assert over.mask[:30].all() and not over.mask[30:].any()
    fig = plots.table_figure(np.array([[0.5, np.nan], [0.9, 1.0]]), ["r1", "r2"], ["c1", "c2"])
    assert sorted(t.get_text() for t in fig.axes[0].texts) == ["0.500", "0.900", "1.000"]


def test_save_figure_writes_png(tmp_path):
    fig = plots.loss_figure({"a": [1.0, 2.0]})
    p = plots.save_figure(fig, tmp_path, "x")
    assert p == tmp_path / "figures" / "x.png" and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
