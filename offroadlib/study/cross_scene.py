"""Cross-scene validation (paper Table II): every variant trained on every subset, scored on all.

For each variant (base, base_DA, BG192, BG256, BG320) and each training subset, the encoder is
trained on that subset's training anchors (once per training seed), K-means is fitted on the same
anchors, and the test drive of every subset (another world: ``new_drive``) is scored: anchor accuracy
R (the paper's number), adjusted Rand index of anchors, and pixel mIoU after Hungarian matching (our
addition: the synthetic data has masks). The K sweep reads the validation drives only. The ranking
of the variants is read from bootstrap intervals over frames and seeds, never from the means alone.
The two baselines (random-init encoder, hand-made features) go through the same K-means and
scoring without training. Columns follow the paper: ``train X: X / Y / Z`` then the mean over the
six off-diagonal (other-subset) cells.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ..data.manifest import Manifest
from . import pipeline

__all__ = ["PAPER_TABLE", "CrossSceneResult", "columns", "run_cross_scene", "table", "paper_table", "summary",
           "markdown_table", "ranking_text"]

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
    """``scores[row][(train, test)] = {"accuracy", "ari", "nmi", "miou"}``: means over ``seeds`` on the
    test subset's new drive (plus ``<metric>_std``); ``per_seed[row][(train, test)]``: one dict per seed
    with ``per_frame`` anchor R and ARI; ``same_drive[row][train]``: R / ARI on the training drive's own
    held-out frames (the paper's diagonal kind), means over seeds; ``intervals[row][metric]``: bootstrap
    interval (frames and seeds) of the mean over other-subset pairs; ``sweep[row] = [mean other R on the
    validation drives per k]``; ``train_seconds[row][train]`` (summed over seeds) and ``steps[row]``
    (0 for baselines)."""

    subsets: list[str]
    rows: list[str]
    ks: list[int]
    seeds: list[int] = field(default_factory=lambda: [0])
    scores: dict[str, dict[tuple[str, str], dict[str, float]]] = field(default_factory=dict)
    per_seed: dict[str, dict[tuple[str, str], list[dict[str, Any]]]] = field(default_factory=dict)
    same_drive: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    intervals: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    sweep: dict[str, list[float]] = field(default_factory=dict)
    train_seconds: dict[str, dict[str, float]] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"subsets": self.subsets, "rows": self.rows, "ks": self.ks, "seeds": self.seeds, "sweep": self.sweep,
                "sweep_split": "val", "test_drive": "new_drive", "train_seconds": self.train_seconds,
                "steps": self.steps, "same_drive": self.same_drive, "intervals": self.intervals,
                "scores": {r: {f"{t}->{e}": v for (t, e), v in s.items()} for r, s in self.scores.items()}}


def _one_seed(row: str, tname: str, tm: Manifest, ms: dict[str, Manifest], cfg, out_dir: Path, K: int,
              ks: Sequence[int], stride: int, n_seg: int, path: str, seed: int, keep_models: bool):
    """Train (or fit) ``row`` on ``tm`` with ``cfg``; score every subset. Returns ``(scores, sweep, seconds, steps)``."""
    from ..evaluation import evaluate as ev
    from ..method.train import train

    if row in PAPER_TABLE:
        result = train(tm, cfg, out_dir, progress=False, checkpoints=False)  # never resumed: no checkpoints
        fn = ev.encoder_embed_fn(result.model, cfg)
        centres, tr = ev.train_centres(fn, tm, K, seed)
        secs, steps = float(result.log["total_s"]), len(result.history)
        if not keep_models:
            result.paths["model"].unlink(missing_ok=True)
    else:
        fn, centres = ev.fitted_baselines(cfg, tm, K, cfg.seed)[row]
        tr = ev.embed_anchors(fn, tm, "train")
        secs, steps = 0.0, 0
    evals = {n: (m, "test", "new_drive") for n, m in ms.items()}
    extra = {"same_drive": (tm, "test", "same_drive"), **{f"val/{n}": (m, "val") for n, m in ms.items() if n != tname}}
    w = tm.calibration.width  # clip, background, window and stride scale with each manifest's width
    strides = {n: ev.scaled_stride(stride, spec[0].calibration.width, w) for n, spec in evals.items()}
    sc = ev.score_models({row: (fn, centres)}, extra, K, n_seg=0, keep=True, train_width=w)[row]  # anchors only
    sc.update(ev.score_models({row: (fn, centres)}, evals, K, n_seg=n_seg, stride=strides, path=path, seed=seed,
                              keep=True, train_width=w)[row])
    val = {n: v["anchors"] for n, v in sc.items() if n.startswith("val/") and v["anchors"] is not None}
    sw = ev.k_sweep(tr.features, val, ks, seed) if val else {}
    sweep = np.mean([sw[n] for n in val], axis=0) if val else np.full(len(ks), np.nan)
    return sc, sweep, secs, steps


def run_cross_scene(manifests: Sequence[Manifest], variants: Sequence[str], out_dir: str | Path, *,
                    fg_size_1920: float, input_size: int, n_neg: int, batch_size: int, steps: int,
                    lr: float, tau: float, dim: int, K: int, ks: Sequence[int], stride: int,
                    n_seg_frames: int, segmentation_path: str = "fast", seed: int = 0,
                    seeds: Optional[Sequence[int]] = None, device: str = "auto", bf16: str = "off",
                    baselines: bool = True, keep_models: bool = False, n_boot: int = 2000,
                    log=print) -> CrossSceneResult:
    """Train every variant on every subset with every seed of ``seeds`` (default ``[seed]``) and score
    every (train, test) pair on the test subset's new drive; see the module docstring.

    Models go to ``out_dir/<variant>/<subset>/seed<s>/`` (loss log and config always; the weights only
    with ``keep_models``). ``steps`` is the training length of every variant. K-means uses ``seed``.
    """
    from ..evaluation.intervals import bootstrap_mean, seed_summary

    ms = {pipeline.subset_name(m): m for m in manifests}
    seeds = [int(s) for s in (seeds if seeds else [seed])]
    res = CrossSceneResult(list(ms), list(variants) + (list(BASELINES) if baselines else []), [int(k) for k in ks],
                           seeds)
    for row in res.rows:
        res.scores[row], res.per_seed[row], res.train_seconds[row], res.same_drive[row] = {}, {}, {}, {}
        sweeps, pooled = [], {"accuracy": {s: [] for s in seeds}, "ari": {s: [] for s in seeds}}
        for tname, tm in ms.items():
            t0 = time.perf_counter()
            same: list[dict[str, float]] = []
            for s in seeds:  # one training run per seed
                cfg = pipeline.train_config(row if row in PAPER_TABLE else "BG256", tm.calibration.width,
                                            fg_size_1920, input_size, n_neg, batch_size, steps, lr,
                                            tau, dim, s, device, bf16=bf16)
                sc, sw, secs, n_steps = _one_seed(row, tname, tm, ms, cfg, Path(out_dir) / row / tname / f"seed{s}",
                                                  K, ks, stride, n_seg_frames, segmentation_path, seed, keep_models)
                res.train_seconds[row][tname] = res.train_seconds[row].get(tname, 0.0) + secs
                res.steps[row] = n_steps
                sweeps.append(sw)
                same.append({k: sc["same_drive"][k] for k in ("accuracy", "ari")})
                for ename in ms:
                    v = sc[ename]
                    res.per_seed[row].setdefault((tname, ename), []).append(
                        {k: v[k] for k in ("accuracy", "ari", "nmi", "miou")} |
                        {"per_frame": {k: [f[k] for f in v.get("per_frame", [])] for k in ("accuracy", "ari")}})
                    if ename != tname:
                        for k in pooled:
                            pooled[k][s] += [f[k] for f in v.get("per_frame", [])]
            for ename in ms:
                runs = res.per_seed[row][(tname, ename)]
                cell = {}
                for k in ("accuracy", "ari", "nmi", "miou"):
                    summ = seed_summary([r[k] for r in runs])
                    cell[k], cell[f"{k}_std"] = summ["mean"], summ["std"]
                res.scores[row][(tname, ename)] = cell
            res.same_drive[row][tname] = {k: seed_summary([x[k] for x in same])["mean"] for k in ("accuracy", "ari")}
            log(f"cross-scene {row} {'trained' if row in PAPER_TABLE else 'fitted'} on {tname} "
                f"({len(seeds)} seed(s)): {time.perf_counter() - t0:.1f} s")
        res.sweep[row] = [float(v) for v in np.nanmean(sweeps, axis=0)]
        res.intervals[row] = {k: bootstrap_mean([pooled[k][s] for s in seeds], n_boot=n_boot, seed=seed)
                              for k in pooled}
    return res


def ranking_text(res: CrossSceneResult, metric: str = "accuracy") -> str:
    """The orderings of the rows that the bootstrap intervals of the mean other-subset score support."""
    from ..evaluation.intervals import ranking

    iv = {r: res.intervals[r][metric] for r in res.rows if metric in res.intervals.get(r, {})}
    pairs = ranking(iv)
    trained = [r for r in res.rows if r in PAPER_TABLE]
    among = [p for p in pairs if all(x in trained for x in p.split(" > "))]
    head = ", ".join(f"{r} {iv[r]['mean']:.3f} [{iv[r]['lo']:.3f}, {iv[r]['hi']:.3f}]" for r in res.rows if r in iv)
    return (f"Mean {metric} on other subsets' new drives, 95 % bootstrap interval over frames and seeds "
            f"{res.seeds}: {head}. Orders the intervals support among trained variants: "
            + (", ".join(among) if among else "none (every pair overlaps)") + "; all orders: "
            + (", ".join(pairs) if pairs else "none") + ".")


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

    Every comparison reads the bootstrap intervals of the mean over other subsets (frames and seeds):
    a difference is called one only where the intervals separate. Compares background variants with
    base_DA (does context help across scenes, as in the paper?), augmentation (base_DA vs base), the
    trained models vs the baselines, and the gap between own-subset and other-subset accuracy.
    """
    from ..evaluation.intervals import separated

    rows, cols, v = table(res)
    mean = dict(zip(rows, v[:, -1]))
    iv = {r: res.intervals.get(r, {}).get("accuracy") for r in rows}
    own = dict(zip(rows, np.nanmean(v[:, [i for i, c in enumerate(columns(res.subsets)) if c[0] == c[1]]], axis=1)))

    def cmp(a: str, b: str) -> str:
        if iv.get(a) is None or iv.get(b) is None:
            return "not compared"
        if not separated(iv[a], iv[b]):
            return "no separable difference"
        return "higher" if mean[a] > mean[b] else "lower"

    out = []
    bg = [r for r in rows if r.startswith("BG")]
    if "base_DA" in mean and bg:
        verdict = {r: cmp(r, "base_DA") for r in bg}
        out.append("Background context against base_DA on other subsets' new drives: "
                   + ", ".join(f"{r} {mean[r]:.4f} ({verdict[r]})" for r in bg) + f" vs base_DA {mean['base_DA']:.4f}; "
                   + ("as in the paper, context helps across scenes." if all(x == "higher" for x in verdict.values())
                      else "the paper found all three higher; here the intervals do not show that."))
    if "base" in mean and "base_DA" in mean:
        d = mean["base_DA"] - mean["base"]
        out.append(f"Augmentation alone changes the cross-scene mean by {d:+.4f} ({cmp('base_DA', 'base')}; "
                   "paper: +0.0069).")
    learned = [r for r in rows if r in PAPER_TABLE]
    if learned:
        base_rows = [r for r in rows if r in BASELINES]
        for b in base_rows:
            above = [r for r in learned if cmp(r, b) == "higher"]
            out.append(f"Trained variants above {b} ({mean[b]:.4f}) with separated intervals: "
                       + (", ".join(above) if above else "none") + f" of {len(learned)}.")
        gap = np.mean([own[r] - mean[r] for r in learned])
        out.append(f"Own-subset minus other-subset accuracy (new drives both), mean over trained models: {gap:+.4f} "
                   "(paper: about +0.11, own subset there = same drive).")
    return " ".join(out)
