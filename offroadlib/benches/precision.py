"""``bench train --precision``: the real recipe trained in fp32 and in bf16 autocast, same data and seed, in
one process: training rates (samples/s of pretraining and of the anchor fine-tuning, crops/s of the whole-frame
network) and the validation anchor scores of both models, so that bf16 is used only where it is as accurate as fp32.

Each model is trained by :func:`offroadlib.method.recipe.train_recipe` (what ``train --profile real`` runs)
and scored by :func:`offroadlib.evaluation.evaluate.evaluate_anchors` against the centres fitted on its
training anchors: per-frame anchor R, ARI and NMI, mean over the frames of ``split``.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Optional

from ..data.manifest import Manifest
from ..errors import OffroadError

__all__ = ["bench_precision", "score_split_of"]


def score_split_of(m: Manifest) -> Optional[str]:
    """The split whose anchors score the two models: ``val`` when the manifest has one, else ``test``."""
    for split in ("val", "test"):
        if m.frames_with_anchors(split):
            return split
    return None


def bench_precision(m: Manifest, recipe, work: Optional[str | Path] = None) -> dict[str, Any]:
    """Train ``recipe`` (a :class:`~offroadlib.method.recipe.Recipe`) on ``m`` with bf16 off and on.

    Returns:
        ``{"split", "n_frames", "fp32": {...}, "bf16": {...}, "speedup_train", "speedup_pretrain",
        "speedup_frame", "ari_difference"}``; each precision: ``train_samples_per_s`` (None when the windows are
        not trained: frame weight 1), ``pretrain_samples_per_s`` (None without pretraining), ``frame_crops_per_s``
        and ``frame_seconds`` (None without the whole-frame network), ``seconds``, ``accuracy`` (anchor R),
        ``ari``, ``nmi``, ``final_loss``.
    Raises:
        OffroadError: no validation or test anchors to score on.
    """
    from ..evaluation.evaluate import evaluate_anchors
    from ..method.embed import encoder_embed_fn
    from ..method.recipe import replace, train_recipe

    split = score_split_of(m)
    if split is None:
        raise OffroadError(f"manifest {m.path}: bench train --precision needs anchors on val or test frames to score")
    out: dict[str, Any] = {"split": split, "recipe": recipe.to_dict()}
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        for name, flag in (("fp32", "off"), ("bf16", "on")):
            run = train_recipe(m, replace(recipe, bf16=flag, frame_bf16=flag), Path(tmp) / name)
            sc = evaluate_anchors(encoder_embed_fn(run["model"], run["config"]), run["centres"], m, split)
            hist = [h["loss"] for h in run["result"].history]
            frame = run["frame_net"] or {}  # None without the whole-frame network
            trained = run["train"]["windows_trained"]  # not at frame_weight 1 (the frame network alone)
            out[name] = {"train_samples_per_s": run["train"].get("samples_per_s") if trained else None,
                         "pretrain_samples_per_s": run["pretrain"].get("samples_per_s"),
                         "seconds": run["seconds"], "accuracy": sc["accuracy"], "ari": sc["ari"], "nmi": sc["nmi"],
                         "n_frames": sc.get("n_frames"), "final_loss": hist[-1] if hist else None,
                         "frame_crops_per_s": frame.get("crops_per_s"), "frame_seconds": frame.get("seconds")}
    f, b = out["fp32"], out["bf16"]
    out["speedup_train"] = ((b["train_samples_per_s"] / f["train_samples_per_s"])
                            if f["train_samples_per_s"] and b["train_samples_per_s"] else None)
    out["speedup_pretrain"] = ((b["pretrain_samples_per_s"] / f["pretrain_samples_per_s"])
                               if f["pretrain_samples_per_s"] and b["pretrain_samples_per_s"] else None)
    out["speedup_frame"] = ((b["frame_crops_per_s"] / f["frame_crops_per_s"])
                            if f["frame_crops_per_s"] and b["frame_crops_per_s"] else None)
    out["ari_difference"] = b["ari"] - f["ari"]
    return out
