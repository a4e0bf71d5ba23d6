"""Notebook output helpers: tables as tables, configs as setting/value rows, figures saved, shown once
and closed, and no repr left as a cell's value."""
from __future__ import annotations

from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from offroadlib.study import present  # noqa: E402


def test_markdown_table_from_rows_and_from_a_mapping():
    text = present.markdown_table({"A": {"R": 0.96432, "frames": 6}, "B": {"R": float("nan")}}, index="subset")
    assert text.splitlines() == ["| subset | R | frames |", "|---|---|---|", "| A | 0.964 | 6 |", "| B | n/a | n/a |"]
    assert present.markdown_table([{"x": 1234.56}], digits=1) == "| x |\n|---|\n| 1235 |"


def test_fmt_units_and_odd_values():
    assert present.fmt(0.12345, 2, "s") == "0.12 s" and present.fmt(None, unit="s") == "n/a"
    assert present.fmt(True) == "yes" and present.fmt("BG256") == "BG256"
    assert present.counts({"behind": 3, "labelled": 10, "nested": {"a": 1}}) == "behind 3, labelled 10"


@dataclass
class Cfg:
    steps: int = 5
    lr: float = 1e-3
    variant: str = "BG256"
    augment: dict = field(default_factory=lambda: {"flip": True})


def test_settings_show_plain_fields_not_a_repr(capsys):
    present.settings(Cfg(), "training")
    out = capsys.readouterr().out
    assert "| steps | 5 |" in out and "| variant | BG256 |" in out and "augment" not in out
    assert "Cfg(" not in out and out.startswith("**training**")


def test_figure_is_saved_closed_and_returns_nothing(tmp_path, capsys):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    n_open = len(plt.get_fignums())
    assert present.figure(fig, tmp_path, "02_loss", "Loss per step.") is None
    assert (tmp_path / "figures" / "02_loss.png").stat().st_size > 0
    assert len(plt.get_fignums()) == n_open - 1 and "*Loss per step.*" in capsys.readouterr().out
    fig, _ = plt.subplots()
    present.figure(fig, None, None, "shown only")
    assert not (tmp_path / "figures" / "None.png").exists()
