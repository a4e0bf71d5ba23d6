"""Matplotlib helpers the study notebooks use (one figure per call; no logic the library lacks).

Every helper returns the ``Figure`` so a notebook can show it and :func:`save_figure` can put it in
the run folder's ``figures/`` (the report's front page). The LiDAR height figures (paper Fig. 9)
are :mod:`offroadlib.plots.heights`. Colours: cluster ids use
:func:`offroadlib.colors.cluster_palette`, true classes the manifest's palette; label maps are
coloured by :func:`offroadlib.colors.colorize`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from ..colors import cluster_palette
from .heights import plot_height_boxes, plot_height_figure

__all__ = ["save_figure", "write_figure", "anchors_figure", "label_counts_figure",
           "composition_figure", "patches_figure", "loss_figure", "similarity_figure", "k_sweep_figure",
           "segmentation_figure", "scores_figure", "maps_figure", "overlay_figure", "table_figure", "plot_height_boxes", "plot_height_figure"]


def save_figure(fig: Any, run_dir: str | Path, name: str, dpi: int = 110) -> Path:
    """Save ``fig`` as ``<run_dir>/figures/<name>.png`` (atomically) and return the path."""
    return write_figure(fig, Path(run_dir) / "figures" / f"{name}.png", dpi)


def write_figure(fig: Any, dest: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as the PNG ``dest`` (atomically) and return the path."""
    from ..io import atomic_path

    with atomic_path(dest) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
    return Path(dest)


def _grid(n: int, cols: int, size: tuple[float, float]) -> tuple[Any, np.ndarray]:
    cols = max(1, min(cols, n))
    rows = max(1, -(-n // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    return fig, axes.ravel()


def anchors_figure(images: Sequence[np.ndarray], boxes: Sequence[np.ndarray], labels: Sequence[np.ndarray],
                   titles: Sequence[str] = (), cols: int = 3) -> Any:
    """Frames ``(H, W, 3)`` with their anchor boxes ``(N, 4) [x, y, w, h]`` coloured by label id."""
    fig, axes = _grid(len(images), cols, (4.0, 2.6))
    for i, (img, b, l) in enumerate(zip(images, boxes, labels)):
        ax = axes[i]
        ax.imshow(img)
        col = cluster_palette(max(int(np.max(l, initial=0)) + 1, 1)) / 255.0
        for (x, y, w, h), lab in zip(np.asarray(b), np.asarray(l)):
            ax.add_patch(Rectangle((x, y), w, h, fill=False, lw=1.5, ec=col[int(lab)]))
        ax.set_title(titles[i] if i < len(titles) else f"{len(b)} anchors", fontsize=9)
    return fig


def label_counts_figure(counts: Sequence[Mapping[int, int]], names: Sequence[str]) -> Any:
    """Stacked bars: anchors per label id on each frame (``counts[i] = {label: n}``)."""
    fig, ax = plt.subplots(figsize=(max(4.0, 0.35 * len(counts) + 2), 3.0))
    labels = sorted({k for c in counts for k in c})
    bottom = np.zeros(len(counts))
    col = cluster_palette(max(labels, default=0) + 1) / 255.0
    for lab in labels:
        v = np.array([c.get(lab, 0) for c in counts], float)
        ax.bar(np.arange(len(counts)), v, bottom=bottom, color=col[lab], label=f"label {lab}")
        bottom += v
    ax.set_xticks(np.arange(len(counts)), names, rotation=90, fontsize=7)
    ax.set_ylabel("anchors")
    ax.set_title("anchors per frame, by label id (ids mean something only within a frame)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    return fig


def composition_figure(image: np.ndarray, centers: np.ndarray, roles: Sequence[str], fg_size: float,
                       bg_size: Optional[float]) -> Any:
    """Paper Fig. 3: the foreground clip and its larger background window drawn on the frame.

    Args:
        image: ``(H, W, 3)`` uint8.
        centers: ``(M, 2)`` ``[x, y]`` of the query, positive, negatives.
        roles: ``(M,)`` names ("query", "positive", "negative").
    """
    fig, ax = plt.subplots(figsize=(8, 8 * image.shape[0] / image.shape[1]))
    ax.imshow(image)
    ax.axis("off")
    col = {"query": "yellow", "positive": "lime", "negative": "red"}
    for (x, y), r in zip(np.asarray(centers), roles):
        c = col.get(r, "white")
        ax.add_patch(Rectangle((x - fg_size / 2, y - fg_size / 2), fg_size, fg_size, fill=False, ec=c, lw=2))
        if bg_size:
            ax.add_patch(Rectangle((x - bg_size / 2, y - bg_size / 2), bg_size, bg_size, fill=False, ec=c, lw=1, ls="--"))
    ax.set_title("query (yellow), positive (green), negatives (red): foreground solid, background dashed", fontsize=9)
    return fig


def patches_figure(samples: np.ndarray, row_titles: Sequence[str], col_titles: Sequence[str] = ()) -> Any:
    """Grid of composed samples ``(R, C, 6 or 3, S, S)`` float in [0, 1]: each cell shows FG | BG side by side."""
    s = np.asarray(samples)
    r, c = s.shape[:2]
    fig, axes = plt.subplots(r, c, figsize=(2.0 * c * (s.shape[2] // 3), 2.1 * r), squeeze=False)
    for i in range(r):
        for j in range(c):
            halves = [s[i, j, k:k + 3].transpose(1, 2, 0) for k in range(0, s.shape[2], 3)]
            axes[i, j].imshow(np.clip(np.concatenate(halves, axis=1), 0, 1))
            axes[i, j].set_xticks([]), axes[i, j].set_yticks([])
            if j == 0:
                axes[i, j].set_ylabel(row_titles[i], fontsize=8)
            if i == 0 and j < len(col_titles):
                axes[i, j].set_title(col_titles[j], fontsize=8)
    return fig


def loss_figure(curves: Mapping[str, Sequence[float]], smooth: int = 10, pyplot: bool = True) -> Any:
    """InfoNCE loss per step for one or more runs (thin: raw; thick: running mean over ``smooth``).
    ``pyplot=False`` builds the figure without pyplot (training writes ``loss.png`` with it: a notebook
    that trains shows no extra figure)."""
    if pyplot:
        fig, ax = plt.subplots(figsize=(6, 3))
    else:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6, 3), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    for name, v in curves.items():
        v = np.asarray(v, float)
        line, = ax.plot(np.arange(1, len(v) + 1), v, lw=0.6, alpha=0.4)
        if len(v) >= smooth > 1:
            ax.plot(np.arange(smooth, len(v) + 1), np.convolve(v, np.ones(smooth) / smooth, "valid"),
                    color=line.get_color(), lw=1.8, label=name)
        else:
            line.set_label(name)
    ax.set_xlabel("step"), ax.set_ylabel("InfoNCE loss")
    ax.legend(fontsize=8)
    return fig


def similarity_figure(image: np.ndarray, boxes: np.ndarray, sims: np.ndarray, query: int,
                      title: str = "") -> Any:
    """Paper Fig. 6: every anchor box filled by its cosine similarity to the query anchor (jet colours,
    from the lowest similarity shown (blue) to 1 (red), so that the contrast is visible)."""
    fig, ax = plt.subplots(figsize=(7, 7 * image.shape[0] / image.shape[1] + 0.6))
    ax.imshow(image)
    ax.axis("off")
    lo = float(np.min(sims)) if len(sims) else -1.0
    cmap, norm = plt.get_cmap("jet"), plt.Normalize(min(lo, 0.999), 1.0)
    for i, ((x, y, w, h), s) in enumerate(zip(np.asarray(boxes), np.asarray(sims))):
        ax.add_patch(Rectangle((x, y), w, h, fc=cmap(norm(s)), alpha=0.75, ec="white" if i == query else "none",
                               lw=2.5))
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.03, label="cosine similarity")
    ax.set_title(title or "similarity to the query anchor (white outline)", fontsize=9)
    return fig


def k_sweep_figure(ks: Sequence[int], curves: Mapping[str, Sequence[float]], ylabel: str = "anchor accuracy",
                   title: str = "") -> Any:
    """Paper Fig. 7: a score against the number of clusters K, one line per curve."""
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    for name, v in curves.items():
        ax.plot(list(ks), list(v), marker="o", ms=3, label=name)
    ax.set_xlabel("K (clusters)"), ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def segmentation_figure(rows: Sequence[Sequence[np.ndarray]], col_titles: Sequence[str],
                        row_titles: Sequence[str] = ()) -> Any:
    """Images side by side: each row one frame (e.g. image | ours | baseline | truth), RGB uint8 each."""
    r, c = len(rows), len(col_titles)
    h, w = rows[0][0].shape[:2]
    fig, axes = plt.subplots(r, c, figsize=(3.2 * c, 3.2 * h / w * r + 0.5),
                             squeeze=False)
    for i, row in enumerate(rows):
        for j, im in enumerate(row):
            axes[i, j].imshow(im)
            axes[i, j].set_xticks([]), axes[i, j].set_yticks([])
            if i == 0:
                axes[i, j].set_title(col_titles[j], fontsize=9)
            if j == 0 and i < len(row_titles):
                axes[i, j].set_ylabel(row_titles[i], fontsize=8)
    fig.tight_layout()
    return fig


def scores_figure(scores: Mapping[str, Mapping[str, float]], title: str = "") -> Any:
    """Grouped bars: ``scores[method][metric]`` (e.g. mIoU, accuracy, ARI for ours and baselines)."""
    methods = list(scores)
    metrics = list(next(iter(scores.values())))
    fig, ax = plt.subplots(figsize=(1.2 + 1.3 * len(metrics) * max(1, len(methods)) / 2.5, 3.2))
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        v = [scores[m][k] for k in metrics]
        bars = ax.bar(np.arange(len(metrics)) + (i - (len(methods) - 1) / 2) * width, v, width, label=m)
        ax.bar_label(bars, fmt="%.2f", fontsize=6)
    ax.set_xticks(np.arange(len(metrics)), metrics)
    ax.set_ylim(0, 1.05)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return fig


def maps_figure(panels: Sequence[tuple[str, np.ndarray]], cols: int = 3, cbar: Sequence[bool] = ()) -> Any:
    """Top-down maps: ``(title, (H, W, 3) uint8 or (H, W) float)``; float panels (NaN = blank) get a colour bar.
    Row 0 is the grid's lowest y (``origin="lower"``), as :class:`~offroadlib.mapping.bev.BevGrid` stores it."""
    fig, axes = _grid(len(panels), cols, (4.0, 4.0))
    for i, (title, m) in enumerate(panels):
        m = np.asarray(m)
        im = axes[i].imshow(np.ma.masked_invalid(m) if m.ndim == 2 else m, origin="lower",
                            cmap="viridis" if m.ndim == 2 else None,
                            vmin=0 if m.ndim == 2 else None, vmax=1 if m.ndim == 2 else None)
        axes[i].axis("on")  # a frame shows the grid's extent (white cells have no votes)
        axes[i].set_xticks([]), axes[i].set_yticks([])
        axes[i].set_title(title, fontsize=9)
        if m.ndim == 2:
            fig.colorbar(im, ax=axes[i], fraction=0.045)
    return fig


def overlay_figure(image: np.ndarray, values: np.ndarray, title: str = "", label: str = "confidence") -> Any:
    """Paper Fig. 10f: a per-pixel value ``(H, W)`` (NaN = none) over the image, in colour."""
    fig, ax = plt.subplots(figsize=(7, 7 * image.shape[0] / image.shape[1] + 0.5))
    ax.imshow(image)
    im = ax.imshow(np.ma.masked_invalid(values), cmap="jet", vmin=0, vmax=1, alpha=0.6)
    fig.colorbar(im, ax=ax, fraction=0.03, label=label)
    ax.axis("off")
    ax.set_title(title, fontsize=9)
    return fig


def table_figure(values: np.ndarray, row_names: Sequence[str], col_names: Sequence[str], title: str = "",
                 fmt: str = "{:.3f}") -> Any:
    """A heat-mapped table ``(R, C)`` float (NaN cells blank) with the value printed in each cell."""
    v = np.asarray(values, float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * v.shape[1], 0.8 + 0.4 * v.shape[0]))
    ax.imshow(np.ma.masked_invalid(v), cmap="RdYlGn", vmin=np.nanmin(v) if np.isfinite(v).any() else 0, vmax=1,
              aspect="auto")
    for (i, j), x in np.ndenumerate(v):
        if np.isfinite(x):
            ax.text(j, i, fmt.format(x), ha="center", va="center", fontsize=7)
    ax.set_xticks(np.arange(v.shape[1]), col_names, fontsize=7, rotation=30)
    ax.set_yticks(np.arange(v.shape[0]), row_names, fontsize=8)
    ax.set_title(title, fontsize=9)
    return fig
