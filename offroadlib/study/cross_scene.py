"""Cross-scene validation (paper Table II): every variant trained on every subset, scored on all.

For each variant (base, base_DA, BG192, BG256, BG320) and each training subset, the encoder is
trained on that subset's training anchors, K-means is fitted on the same anchors, and the held-out
frames of every subset are scored: anchor accuracy R (the paper's number), adjusted Rand index of
anchors, and pixel mIoU after Hungarian matching (our addition: the synthetic data has masks).
The two baselines (random-init encoder, hand-made features) go through the same K-means and
scoring without training. Columns follow the paper: ``train X: X / Y / Z`` then the mean over the
six off-diagonal (other-subset) cells.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from ..manifest import Manifest
from . import pipeline

__all__ = ["PAPER_TABLE", "CrossSceneResult", "columns", "run_cross_scene", "table", "paper_table", "summary",
           "markdown_table"]

# Table II of the paper (anchor accuracy R): per variant, train subset -> [own, other, other] in the
# paper's column order (A: A/B/C, B: B/A/C, C: C/A/B), and the mean on other subsets.
PAPER_TABLE: dict[str, dict[str, Any]] = {
    "base": {"A": [.9854, .8548, .8509], "B": [.9997, .7957, .8492], "C": [.9966, .8288, .9258], "mean": .8509},
    "base_DA": {"A": [.9693, .8792, .8422], "B": [.9959, .8210, .8625], "C": [.9913, .8296, .9119], "mean": .8578},
    "BG192": {"A": [.9939, .9330, .8650], "B": [.9994, .8524, .8899], "C": [.9944, .8653, .9468], "mean": .8920},
    "BG256": {"A": [.9987, .9360, .8627], "B": [.9991, .8577, .8839], "C": [.9934, .8665, .9512], "mean": .8930},
    "BG320": {"A": [.9986, .9433, .8559], "B": [.9980, .8667, .8895], "C": [.9958, .8776, .9544], "mean": .8979},
}
BASELINES = ("random_init", "handcrafted")


def columns(subsets: Sequence[str]) -> list[tuple[str, str]]:
    """``(train, test)`` pairs in the paper's order: each training subset first on itself, then the others.

    Examples:
        >>> columns(["A", "B", "C"])[:4]
        [('A', 'A'), ('A', 'B'), ('A', 'C'), ('B', 'B')]
        >>> columns(["A", "B", "C"])[4:6]
        [('B', 'A'), ('B', 'C')]
    """
    return [(t, e) for t in subsets for e in [t] + [s for s in subsets if s != t]]


@dataclass
class CrossSceneResult:
    """``scores[row][(train, test)] = {"accuracy", "ari", "nmi", "miou"}``; ``sweep[row] = [mean other R per k]``;
    ``train_seconds[row][train]`` and ``steps[row]`` (0 for baselines)."""

    subsets: list[str]
    rows: list[str]
    ks: list[int]
    scores: dict[str, dict[tuple[str, str], dict[str, float]]] = field(default_factory=dict)
    sweep: dict[str, list[float]] = field(default_factory=dict)
    train_seconds: dict[str, dict[str, float]] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"subsets": self.subsets, "rows": self.rows, "ks": self.ks, "sweep": self.sweep,
                "train_seconds": self.train_seconds, "steps": self.steps,
                "scores": {r: {f"{t}->{e}": v for (t, e), v in s.items()} for r, s in self.scores.items()}}


def _score_sets(embed_fn, centres: np.ndarray, evals: dict[str, Manifest], anchor_sets: dict[str, Any],
                K: int, stride: int, n_seg: int, path: str, seed: int) -> dict[str, dict[str, float]]:
    out = {}
    for name, m in evals.items():
        s = anchor_sets[name]
        r = pipeline.anchor_scores(s[0], s[1], s[2], centres)
        frames = pipeline.eval_frames(m, n_seg) if n_seg > 0 else []
        if frames:
            segs = pipeline.segment_frames(embed_fn, m, frames, centres, stride, path)
            px = pipeline.pixel_scores(segs, pipeline.masks_of(m, frames), m.ignore_ids, n_pred=K, seed=seed)
            r["miou"] = px["miou"]
        else:
            r["miou"] = math.nan
        out[name] = r
    return out


def _fn_anchor_sets(embed_fn, manifests: dict[str, Manifest], split: str) -> dict[str, tuple]:
    from ..patches import box_centers

    out = {}
    for name, m in manifests.items():
        frames = m.frames_with_anchors(split)
        z = np.concatenate([embed_fn(m.load_image(f), box_centers(f.anchor_boxes())) for f in frames])
        lab = np.concatenate([f.anchor_labels() for f in frames])
        fi = np.concatenate([np.full(len(f.anchor_labels()), i) for i, f in enumerate(frames)])
        out[name] = (z, lab, fi)
    return out


def run_cross_scene(manifests: Sequence[Manifest], variants: Sequence[str], out_dir: str | Path, *,
                    fg_size_1920: float, input_size: int, n_neg: int, batch_size: int, steps: int,
                    lr: float, tau: float, dim: int, K: int, ks: Sequence[int], stride: int,
                    n_seg_frames: int, segmentation_path: str = "fast", seed: int = 0, device: str = "auto",
                    baselines: bool = True, keep_models: bool = False, log=print) -> CrossSceneResult:
    """Train every variant on every subset and score every (train, test) pair; see the module docstring.

    Models go to ``out_dir/<variant>/<subset>/`` (loss log and config always; the weights only with
    ``keep_models``: 15 encoders take hundreds of MB). ``steps`` is the training length of every variant.
    """
    from ..cluster import fit_centres
    from ..train import train

    ms = {pipeline.subset_name(m): m for m in manifests}
    names = list(ms)
    res = CrossSceneResult(names, list(variants) + (list(BASELINES) if baselines else []), [int(k) for k in ks])
    for row in res.rows:
        res.scores[row], res.train_seconds[row] = {}, {}
        sweeps = []
        for tname, tm in ms.items():
            cfg = pipeline.train_config(row if row in PAPER_TABLE else "BG256", tm.calibration.width, fg_size_1920,
                                        input_size, n_neg, batch_size, steps, lr, tau, dim,
                                        seed, device)
            t0 = time.perf_counter()
            if row in PAPER_TABLE:
                result = train(tm, cfg, Path(out_dir) / row / tname, progress=False)
                fn = pipeline.model_embed_fn(result.model, cfg)
                res.train_seconds[row][tname] = float(result.log["total_s"])
                res.steps[row] = len(result.history)
                result.paths["checkpoint"].unlink(missing_ok=True)
                if not keep_models:
                    result.paths["model"].unlink(missing_ok=True)
            else:
                fn, _ = pipeline.baselines(cfg, tm, K, seed)[row]
                res.train_seconds[row][tname], res.steps[row] = 0.0, 0
            tr = _fn_anchor_sets(fn, {tname: tm}, "train")[tname]
            centres = fit_centres(tr[0], K, seed)
            sets = _fn_anchor_sets(fn, ms, "test")
            sc = _score_sets(fn, centres, ms, sets, K, stride, n_seg_frames, segmentation_path, seed)
            for ename, v in sc.items():
                res.scores[row][(tname, ename)] = v
            others = {n: s for n, s in sets.items() if n != tname}
            sw = pipeline.k_sweep(tr[0], {n: SimpleNamespace(features=s[0], labels=s[1], frame_index=s[2])
                                          for n, s in others.items()}, ks, seed) if others else {}
            sweeps.append(np.mean([sw[n] for n in others], axis=0) if others else np.full(len(ks), np.nan))
            log(f"cross-scene {row} {'trained' if row in PAPER_TABLE else 'fitted'} on {tname}: {time.perf_counter() - t0:.1f} s")
        res.sweep[row] = [float(v) for v in np.mean(sweeps, axis=0)]
    return res


def table(res: CrossSceneResult, metric: str = "accuracy") -> tuple[list[str], list[str], np.ndarray]:
    """``(row names, column names, values (R, 3 * S... + 1))``: the pairs in paper order, then the mean
    over other-subset pairs."""
    cols = columns(res.subsets)
    vals = np.array([[res.scores[r][c][metric] for c in cols] for r in res.rows], float)
    off = np.array([t != e for t, e in cols])
    mean = np.nanmean(vals[:, off], axis=1) if off.any() else np.full(len(res.rows), np.nan)
    return res.rows, [f"{t}->{e}" for t, e in cols] + ["mean other"], np.c_[vals, mean]


def paper_table(rows: Sequence[str] = tuple(PAPER_TABLE)) -> tuple[list[str], list[str], np.ndarray]:
    """The paper's Table II in :func:`table`'s layout (subsets A, B, C)."""
    cols = columns(["A", "B", "C"])
    vals = [[PAPER_TABLE[r][t][[e for e in [t] + [s for s in "ABC" if s != t]].index(e)] for t, e in cols]
            + [PAPER_TABLE[r]["mean"]] for r in rows]
    return list(rows), [f"{t}->{e}" for t, e in cols] + ["mean other"], np.array(vals, float)


def markdown_table(rows: Sequence[str], cols: Sequence[str], vals: np.ndarray, fmt: str = "{:.4f}") -> str:
    """A Markdown table of ``vals (R, C)`` (for ``IPython.display.Markdown`` or a report)."""
    head = "| model | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols) + "\n"
    return head + "".join("| " + r + " | " + " | ".join(fmt.format(v) if np.isfinite(v) else "-" for v in row)
                          + " |\n" for r, row in zip(rows, vals))


def summary(res: CrossSceneResult) -> str:
    """A short factual reading of the accuracy table, computed from the numbers (no fixed claims).

    Compares, on the mean over other subsets: background variants vs base_DA (does context help
    across scenes, as in the paper?), augmentation (base_DA vs base), the best model vs the
    baselines, and the gap between own-subset and other-subset accuracy.
    """
    rows, cols, v = table(res)
    mean = dict(zip(rows, v[:, -1]))
    own = dict(zip(rows, np.nanmean(v[:, [i for i, c in enumerate(columns(res.subsets)) if c[0] == c[1]]], axis=1)))
    out = []
    bg = [r for r in rows if r.startswith("BG")]
    if "base_DA" in mean and bg:
        better = [r for r in bg if mean[r] > mean["base_DA"]]
        out.append(f"Background context: {len(better)} of {len(bg)} BG variants beat base_DA on other subsets "
                   f"(base_DA {mean['base_DA']:.4f}; " + ", ".join(f"{r} {mean[r]:.4f}" for r in bg) + "); "
                   + ("as in the paper, context helps across scenes." if len(better) == len(bg) else
                      "the paper found all three better; here " + ("none is." if not better else "only some are.")))
    if "base" in mean and "base_DA" in mean:
        d = mean["base_DA"] - mean["base"]
        out.append(f"Augmentation alone changes the cross-scene mean by {d:+.4f} (paper: +0.0069).")
    learned = [r for r in rows if r in PAPER_TABLE]
    if learned:
        best = max(learned, key=lambda r: mean[r])
        base_rows = [r for r in rows if r in BASELINES]
        out.append(f"Best trained model on other subsets: {best} ({mean[best]:.4f}); "
                   + ", ".join(f"{r} {mean[r]:.4f}" for r in base_rows) + ".")
        gap = np.mean([own[r] - mean[r] for r in learned])
        out.append(f"Own-subset minus other-subset accuracy, mean over trained models: {gap:+.4f} (paper: about +0.11).")
    return " ".join(out)
