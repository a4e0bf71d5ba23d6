"""LiDAR height statistics as box plots per label (paper Fig. 9); the numbers come from
:func:`offroadlib.mapping.lidar.height_stats`."""
from __future__ import annotations

from typing import Any, Mapping, Optional

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_height_boxes", "plot_height_figure"]


def _lookup(table: Any, i: int, default: Any) -> Any:
    if table is None or isinstance(table, Mapping):
        return default if table is None else table.get(i, default)
    return table[i] if 0 <= i < len(table) else default


def plot_height_boxes(stats: Mapping[int, Any], colors: Any, names: Any, ax: Any = None, key: str = "cell_mean",
                      title: Optional[str] = None, ylabel: Optional[str] = None, log: bool = False) -> Any:
    """Box plots of one statistic per label, boxes filled in the label colours (paper Fig. 9).

    Args:
        stats: ``{id: dict from height_stats}`` or ``{id: (n,) array}``; key: ``"height"``,
            ``"cell_mean"`` or ``"cell_var"``; colors: ``(L, 3)`` uint8/float palette or ``{id: rgb}``;
            names: list or ``{id: name}``; ax: matplotlib axes (a new figure when None);
            log: logarithmic y axis (variances span decades).

    Returns:
        the matplotlib ``Figure``.
    """
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * max(len(stats), 1), 3.2)) if ax is None else (ax.figure, ax)
    ids = list(stats)
    data = [np.asarray(stats[i][key] if isinstance(stats[i], Mapping) else stats[i], dtype=float) for i in ids]
    data = [d if d.size else np.array([np.nan]) for d in data]
    bp = ax.boxplot(data, patch_artist=True, showfliers=False, widths=0.6)
    for patch, i in zip(bp["boxes"], ids):
        c = np.asarray(_lookup(colors, i, (128, 128, 128)), dtype=float)
        patch.set_facecolor(c / 255.0 if c.max() > 1.0 else c)
        patch.set_edgecolor("black")
    for med in bp["medians"]:
        med.set_color("black")
    ax.set_xticks(range(1, len(ids) + 1), [str(_lookup(names, i, i)) for i in ids], rotation=30, ha="right")
    default_y = {"height": "point height (m)", "cell_mean": "cell mean height (m)", "cell_var": "cell height variance (m²)"}
    ax.set_ylabel(ylabel or default_y.get(key, key))
    ax.set_title(title or "")
    ax.set_yscale("log" if log else "linear")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def plot_height_figure(stats: Mapping[int, Any], colors: Any, names: Any, truth: Optional[Mapping[int, Any]] = None,
                       truth_colors: Any = None, truth_names: Any = None, log_var: bool = False) -> Any:
    """Fig. 9 layout: cell mean height (top) and cell height variance (bottom, log axis with ``log_var``)
    per cluster, and per true class in a second column when ``truth`` stats are given. Returns the ``Figure``."""
    ncol = 1 if truth is None else 2
    fig, axes = plt.subplots(2, ncol, figsize=(4.2 * ncol, 6.0), squeeze=False)
    for c, (st, col, nm, who) in enumerate([(stats, colors, names, "clusters"),
                                             (truth, truth_colors, truth_names, "true classes")][:ncol]):
        plot_height_boxes(st, col, nm, ax=axes[0, c], key="cell_mean", title=f"height, {who}")
        plot_height_boxes(st, col, nm, ax=axes[1, c], key="cell_var", title=f"height variance, {who}", log=log_var)
    fig.tight_layout()
    return fig
