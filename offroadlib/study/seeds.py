"""The main model over several training seeds: train, cluster and score each, report mean and spread.

Scores are per subset and per evaluation set, named by place (:mod:`offroadlib.data.splits`):
``val`` (validation drive: every choice reads it), ``same_drive`` (held-out frames of the training
drive, the paper's kind of score: near-duplicates of training frames) and ``new_drive`` (test drive
through another world: the honest held-out score). Metric keys: ``accuracy`` (anchor R), ``ari``,
``nmi``, and ``miou`` / ``pixel_accuracy`` where frames are segmented. Each number is summarised over
seeds by :func:`offroadlib.evaluation.intervals.seed_summary` (``mean``, ``std``, ``min``, ``max``, ``n``, ``values``).

Run-folder layout: the first seed's model and centres are ``model/`` and ``clusters/centres.npz`` (the
run-folder contract); seed ``s`` of the others: ``models/seed<s>/`` and ``clusters/seed<s>.npz``.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ..data.manifest import Manifest
from . import pipeline

__all__ = ["EVAL_SETS", "model_dir", "centres_file", "train_seeds", "loss_curves", "train_seconds", "load_seed_models",
           "load_seed_centres", "eval_sets", "score_seeds", "pixel_seeds", "summarize", "world_seeds"]

EVAL_SETS = ("val", "same_drive", "new_drive")


def model_dir(run_dir: str | Path, s: int, seeds: Sequence[int]) -> Path:
    """Folder of the model trained with seed ``s`` (``model/`` for the first of ``seeds``)."""
    return Path(run_dir) / ("model" if int(s) == int(seeds[0]) else f"models/seed{int(s)}")


def centres_file(run_dir: str | Path, s: int, seeds: Sequence[int]) -> Path:
    """Centres of seed ``s``'s model (``clusters/centres.npz`` for the first of ``seeds``)."""
    return Path(run_dir) / "clusters" / ("centres.npz" if int(s) == int(seeds[0]) else f"seed{int(s)}.npz")


def train_seeds(m: Manifest, seeds: Sequence[int], run_dir: str | Path, variant: str, recipe: str = "",
                recipe_overrides: Optional[dict[str, Any]] = None, **cfg: Any) -> dict[int, Any]:
    """Train one encoder per seed of ``seeds`` on ``m``'s training frames (``cfg``: the other
    :func:`~offroadlib.study.pipeline.train_config` arguments). Returns ``{seed: TrainResult}``.

    With ``recipe`` (a profile name such as ``real``, or a YAML file with a ``recipe`` mapping) each seed
    runs :func:`offroadlib.method.recipe.train_recipe` instead: what ``train --profile <recipe>`` runs,
    pretraining included, with ``recipe_overrides`` (``train --set``) on top; ``variant`` and ``cfg``
    are then unused. Its pretraining log and centres go to ``run_dir/recipe/seed<s>/``."""
    from ..method.train import train

    out = {}
    if recipe:
        from ..method.recipe import recipe_from_profile, train_recipe

        for s in seeds:  # one pretraining + fine-tuning per seed
            rec = recipe_from_profile(recipe, {**(recipe_overrides or {}), "seed": int(s)})
            run = train_recipe(m, rec, Path(run_dir) / "recipe" / f"seed{int(s)}", model_dir=model_dir(run_dir, s, seeds))
            out[int(s)] = run["result"]
        return out
    for s in seeds:  # one training run per seed
        c = pipeline.train_config(variant, m.calibration.width, seed=int(s), **cfg)
        out[int(s)] = train(m, c, model_dir(run_dir, s, seeds), progress=False)
    return out


def loss_curves(results: dict[int, Any]) -> tuple[dict[int, list[float]], str]:
    """``({seed: per-step losses}, kind)`` of :func:`train_seeds`' results: the windows' InfoNCE (``"windows"``),
    or the whole-frame network's loss (``"frame"``) for a recipe whose windows are not trained (frame weight 1)."""
    if next(iter(results.values())).history:
        return {s: [h["loss"] for h in r.history] for s, r in results.items()}, "windows"
    return {s: list(r.log["frame_net"]["history"]) for s, r in results.items()}, "frame"


def train_seconds(result: Any) -> float:
    """Wall time of one seed's training: the windows' and, with a recipe's, the whole-frame network's."""
    return float(result.log["total_s"]) + float((result.log.get("frame_net") or {}).get("seconds", 0.0))


def load_seed_models(run_dir: str | Path, seeds: Sequence[int]) -> dict[int, tuple[Any, Any]]:
    """``{seed: (model, cfg)}`` of the models :func:`train_seeds` wrote."""
    from ..method.checkpoint import load_model

    return {int(s): load_model(model_dir(run_dir, s, seeds)) for s in seeds}


def load_seed_centres(run_dir: str | Path, seeds: Sequence[int]) -> dict[int, np.ndarray]:
    """``{seed: centres (K, D)}`` written by notebook 03."""
    from ..method.cluster import load_centres

    return {int(s): load_centres(centres_file(run_dir, s, seeds))[0] for s in seeds}


def eval_sets(m: Manifest) -> dict[str, tuple]:
    """``{set: (manifest, split, drive)}`` for :func:`offroadlib.evaluation.evaluate.score_models`."""
    return {"val": (m, "val", None), "same_drive": (m, "test", "same_drive"), "new_drive": (m, "test", "new_drive")}


def world_seeds(m: Manifest, drive: str = "new_drive") -> list[int]:
    """World seeds of the synthetic drives of ``drive`` test frames (sequence ``<subset><seed>``); [] else."""
    from ..data.splits import frames_of

    frames = frames_of(m, "val") if drive == "val" else frames_of(m, "test", drive)
    seqs = sorted({f.sequence for f in frames if f.sequence})
    found = [re.fullmatch(rf"{re.escape(m.subset or '')}(\d+)", s) for s in seqs] if m.dataset == "synthetic" else []
    return [int(x.group(1)) for x in found if x]


def summarize(per_seed: dict[int, dict[str, dict[str, dict[str, float]]]]) -> dict[str, dict[str, dict]]:
    """``{subset: {set: {metric: seed_summary}}}`` of ``{seed: {subset: {set: {metric: value}}}}``."""
    from ..evaluation.intervals import seed_summary

    first = next(iter(per_seed.values()))
    return {sub: {es: {k: seed_summary([per_seed[s][sub][es][k] for s in per_seed]) for k in v}
                  for es, v in sets.items()} for sub, sets in first.items()}


def score_seeds(models: dict[int, tuple[Any, Any]], train: Manifest, subsets: Sequence[Manifest], K: int,
                kmeans_seed: int, ks: Sequence[int] = (), run_dir: Optional[str | Path] = None) -> dict[str, Any]:
    """Per seed: K-means on ``train``'s training anchors, anchor scores of every subset's sets
    (:data:`EVAL_SETS`) and the K sweep on the validation sets only.

    Returns:
        ``per_seed`` ``{seed: {subset: {set: {accuracy, ari, nmi, n_frames}}}}`` (plus ``train``),
        ``subsets`` (:func:`summarize` of it), ``sweep`` ``{subset: [val accuracy per k, mean over seeds]}``,
        ``k_best_val`` (the k of the best mean validation accuracy), ``centres`` ``{seed: (K, D)}``
        (saved to :func:`centres_file` when ``run_dir`` is given), ``random_init`` and ``handcrafted``: the
        same scores of the untrained encoder (the floor training must clear) and of the hand-made Lab + LBP
        features (``{subset: {set: {...}}}``; both clustered on the same training anchors).
    """
    from ..evaluation import evaluate as ev
    from ..method.cluster import save_centres

    per_seed, sweeps, centres_all = {}, [], {}
    seeds = list(models)
    for s, (model, cfg) in models.items():  # one clustering per trained model
        fn = ev.encoder_embed_fn(model, cfg)
        centres, tr = ev.train_centres(fn, train, K, kmeans_seed)
        centres_all[s] = centres
        if run_dir is not None:
            save_centres(centres_file(run_dir, s, seeds), centres, {"K": K, "seed": kmeans_seed, "model_seed": s})
        evals = {f"{pipeline.subset_name(m)}/{es}": spec for m in subsets for es, spec in eval_sets(m).items()}
        sc = ev.score_models({"m": (fn, centres)}, evals, K, n_seg=0, keep=True, train_width=train.calibration.width)["m"]
        row: dict[str, dict[str, dict[str, float]]] = {"train": {"train": {
            k: v for k, v in ev.anchor_scores(tr, centres).items() if k in ev.SCORE_KEYS}}}
        for key, r in sc.items():
            sub, es = key.split("/")
            row.setdefault(sub, {})[es] = {k: r[k] for k in ev.SCORE_KEYS}
        per_seed[s] = row
        val = {k.split("/")[0]: r["anchors"] for k, r in sc.items() if k.endswith("/val") and r["anchors"] is not None}
        sweeps.append(ev.k_sweep(tr.features, val, ks, kmeans_seed) if ks else {})
    sweep = {n: [float(np.mean([sw[n][i] for sw in sweeps])) for i in range(len(ks))] for n in sweeps[0]} if ks else {}
    baselines = ev.fitted_baselines(next(iter(models.values()))[1], train, K, kmeans_seed)  # fitted on train anchors
    evals = {f"{pipeline.subset_name(m)}/{es}": spec for m in subsets for es, spec in eval_sets(m).items()}
    base: dict[str, dict[str, dict[str, dict[str, float]]]] = {name: {} for name in baselines}
    for name, scored in ev.score_models(baselines, evals, K, n_seg=0, train_width=train.calibration.width).items():
        for key, r in scored.items():
            sub, es = key.split("/")
            base[name].setdefault(sub, {})[es] = {k: r[k] for k in ev.SCORE_KEYS}
    first = pipeline.subset_name(train)
    best = int(ks[int(np.nanargmax(sweep[first]))]) if ks and sweep.get(first) else None
    return {"per_seed": per_seed, "subsets": summarize(per_seed), "sweep": sweep, "k_best_val": best,
            "centres": centres_all, "random_init": base["random_init"], "handcrafted": base["handcrafted"]}


def pixel_seeds(models: dict[int, tuple[Any, Any]], centres: dict[int, np.ndarray], subsets: Sequence[Manifest],
                K: int, stride: int, n_seg: int, seed: int, sets: Sequence[str] = ("same_drive", "new_drive")
                ) -> dict[str, Any]:
    """Hungarian mIoU / pixel accuracy per seed on ``n_seg`` frames of each subset's ``sets``, by the
    batched exact path (the same for every seed; for a model whose frame network alone is its embedding, that
    network's map read at every window, :func:`~offroadlib.method.frame_net.frame_only`). ``stride`` is in pixels
    of the first subset's width and scales with each subset's (as clip and background do). Returns ``per_seed``
    and ``subsets`` (:func:`summarize`)."""
    from ..evaluation import evaluate as ev

    per_seed = {}
    w0 = subsets[0].calibration.width
    evals = {f"{pipeline.subset_name(m)}/{es}": eval_sets(m)[es] for m in subsets for es in sets}
    strides = {k: ev.scaled_stride(stride, spec[0].calibration.width, w0) for k, spec in evals.items()}
    for s, (model, cfg) in models.items():  # one model per seed
        sc = ev.score_models({"m": (ev.encoder_embed_fn(model, cfg), centres[s])}, evals, K, n_seg=n_seg,
                             stride=strides, path="fast", seed=seed, train_width=w0)["m"]
        row: dict[str, dict[str, dict[str, float]]] = {}
        for key, r in sc.items():
            sub, es = key.split("/")
            row.setdefault(sub, {})[es] = {"miou": r["miou"], "pixel_accuracy": r["pixel_accuracy"]}
        per_seed[s] = row
    return {"per_seed": per_seed, "subsets": summarize(per_seed)}
