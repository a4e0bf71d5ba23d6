"""The schema of ``metrics.json``: per notebook, every key with its type, unit and meaning.

``metrics.json`` is ``{notebook name: {key: value}}``, the merge of ``metrics/<nb>.json``. This module is
the one description of it: :func:`json_schema` gives a JSON Schema (draft 2020-12, written to
``docs/metrics.schema.json``), :func:`markdown` the reference page ``docs/metrics.md``, and
:func:`check` what a run's file breaks (missing required keys, wrong types, undocumented keys).
Required keys are the runner's ``EXPECTED_METRICS`` (finite numbers every finished notebook writes).
Regenerate the docs after a change::

    python -m offroadlib.study.schema          # writes docs/metrics.md and docs/metrics.schema.json

Examples:
    >>> errors = check({"02_training": {"final_loss": "low", "lr_note": 1}}, ["02_training", "03_clustering"])
    >>> errors[0], [e for e in errors if "final_loss" in e or "lr_note" in e]
    ('03_clustering: missing', ["02_training.final_loss: 'low' is not of type 'number', 'null'", '02_training.lr_note: not in the schema (describe it in offroadlib/study/schema.py)'])
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

__all__ = ["FIELDS", "json_schema", "check", "undocumented", "markdown", "write_docs"]

N, I, S, O, A = "number", "integer", "string", "object", "array"
FRAC = "fraction 0-1"
# notebook -> [(key, or a regex starting with "^"), type, unit, meaning]
FIELDS: dict[str, list[tuple[str, str, str, str]]] = {
    "01_annotations": [
        ("n_frames", I, "frames", "frames of the training drive (first manifest)"),
        ("n_train_frames", I, "frames", "frames carrying training anchors"),
        ("n_test_frames", I, "frames", "frames carrying held-out (evaluation) anchors"),
        ("n_anchors", I, "anchors", "anchors on the training frames"),
        ("anchors_per_frame", N, "anchors", "mean anchors per training frame"),
        ("labels_per_frame", N, "labels", "mean distinct label ids per training frame"),
        ("subsets", O, "", "the same counts for every manifest, keyed by subset name"),
        ("fg_size_px", N, "px", "foreground clip side in the training drive's pixels"),
        ("bg_size_px", N, "px", "background window side in the training drive's pixels"),
        ("n_val_frames", I, "frames", "frames carrying validation anchors (the drive every choice reads)"),
        ("n_same_drive_frames", I, "frames", "annotated test frames on the training drive (near-duplicates)"),
        ("n_new_drive_frames", I, "frames", "annotated test frames on drives without training frames (other places)"),
    ],
    "02_training": [
        ("first_loss", N, "nats", "InfoNCE loss, mean of the first 10 % of steps"),
        ("final_loss", N, "nats", "InfoNCE loss, mean of the last 10 % of steps"),
        ("chance_loss", N, "nats", "log(1 + n_neg): the loss of an encoder that tells nothing apart"),
        ("steps", I, "steps", "training steps run"),
        ("train_seconds", N, "s", "wall time of the training (windows, and a recipe's frame network)"),
        ("query_pos_sim", N, "cosine", "mean similarity of a held-out query anchor to anchors of its label"),
        ("query_neg_sim", N, "cosine", "mean similarity of the query to anchors of other labels"),
        ("variant", S, "", "the main model's variant (base, base_DA, BG192, BG256, BG320), or \"recipe <profile>\" (parameter recipe)"),
        ("seeds", A, "", "[seed]: training seeds of the main model (the first one's model is model/)"),
        ("similarity_split", S, "", "split of the frame the similarity figure and query_*_sim use (val)"),
        ("final_loss_per_seed", O, "nats", "{seed: final_loss}"),
        ("train_seconds_per_seed", O, "s", "{seed: wall time of that seed's training}"),
        ("loss_of", S, "", "whose loss the *_loss and steps fields are: windows (InfoNCE) or frame (the frame network's, "
                           "frame_weight 1: the windows untrained)"),
    ],
    "03_clustering": [
        ("K", I, "clusters", "number of K-means clusters"),
        ("anchor_accuracy_train", N, FRAC, "anchor accuracy R (Rand index) on the training anchors"),
        ("anchor_accuracy_test", N, FRAC, "R on the first subset's new test drive (another world), mean over seeds"),
        ("anchor_accuracy_same_drive", N, FRAC, "R on held-out frames of the training drive (near-duplicates), mean over seeds"),
        ("anchor_accuracy_other", N, FRAC, "R on the other subsets' new test drives, mean over subsets and seeds"),
        ("subsets", O, FRAC, "{subset: {val | same_drive | new_drive: {accuracy | ari | nmi: {mean, std, min, max, n, values} over training seeds}}}"),
        ("train", O, FRAC, "{accuracy | ari | nmi: {mean, std, min, max, n, values} over training seeds}: on the training anchors"),
        ("random_init", O, FRAC, "{subset: {set: {accuracy, ari, nmi, n_frames}}}: the untrained encoder (the floor)"),
        ("handcrafted", O, FRAC, "{subset: {set: {accuracy, ari, nmi, n_frames}}}: the hand-made Lab + LBP features, "
                                 "clustered on the same training anchors"),
        ("seeds", A, "", "[seed]: training seeds scored"),
        ("k_best_val", I, "clusters", "K with the best mean validation R on the first subset (the study keeps K)"),
        ("new_drive_world_seeds", O, "", "{subset: [world seed]}: synthetic worlds of the new test drives"),
        ("val_world_seeds", O, "", "{subset: [world seed]}: synthetic worlds of the validation drives"),
        ("k_sweep", O, FRAC, "{ks: [K...], split: val, subset: [validation R per K, mean over seeds]}"),
        ("ablation", O, FRAC, "{overrides: recipe values changed, subsets: {subset: {set: {metric: seed summary}}}}: the same seeds trained without that part of the recipe (parameter recipe_ablation)"),
    ],
    "04_segmentation": [
        ("miou", N, FRAC, "ours: pixel mIoU on held-out frames after Hungarian matching of clusters to classes"),
        ("pixel_accuracy", N, FRAC, "ours: pixel accuracy after the same matching"),
        ("ari", N, FRAC, "ours: adjusted Rand index of pixels vs classes"),
        ("nmi", N, FRAC, "ours: normalised mutual information of pixels vs classes"),
        ("miou_random_init", N, FRAC, "pixel mIoU of the random-init encoder baseline"),
        ("miou_handcrafted", N, FRAC, "pixel mIoU of the hand-made Lab + LBP baseline"),
        ("methods", O, FRAC, "{ours | random_init | handcrafted: {miou, pixel_accuracy, ari, nmi}}"),
        ("n_frames", I, "frames", "held-out frames segmented and scored"),
        ("seconds_per_frame", O, "s", "{method: mean segmentation time per frame}"),
        ("path", S, "", "fast path used: student (distilled), frame (the frame network alone) or batched_exact"),
        ("distill_steps", I, "steps", "distillation steps of the dense student (0: none)"),
        ("distill_seconds", N, "s", "wall time of the distillation"),
        ("exact", O, FRAC, "ours through the exact sliding window: {miou, pixel_accuracy, ari, nmi}"),
        ("exact_seconds_per_frame", N, "s", "exact sliding window, mean time per frame"),
        ("fast_exact_agreement", N, FRAC, "share of pixels where the fast and exact paths give the same label"),
        ("frames_drive", S, "", "new_drive or same_drive: where the frames scored above lie"),
        ("seeds", A, "", "[seed]: training seeds of the per-seed table"),
        ("subsets", O, FRAC, "{subset: {same_drive | new_drive: {miou | pixel_accuracy: {mean, std, min, max, n, values} over training seeds}}}: batched exact path"),
        ("miou_new_drive", N, FRAC, "first subset, new drive, mean mIoU over seeds"),
        ("miou_same_drive", N, FRAC, "first subset, same drive, mean mIoU over seeds"),
        ("superpixels", S, "", "superpixel refinement of the scored labels (slic | felzenszwalb; parameter superpixels)"),
        ("miou_superpixel", N, FRAC, "ours: pixel mIoU of the same frames after superpixel refinement (majority label per superpixel)"),
        ("superpixel_methods", O, FRAC, "{ours | random_init | handcrafted: {miou, pixel_accuracy, ari, nmi}} after superpixel refinement"),
    ],
    "05_lidar_analysis": [
        ("n_points_labelled", I, "points", "LiDAR points that took a pixel's label"),
        ("counts", O, "points", "{behind, outside, unsegmented, labelled, ...}: where every point went"),
        ("height_mean_spread", N, "m", "max - min over clusters of the median cell height"),
        ("cluster_median_height", O, "m", "{cluster id: median height above local ground per 0.5 m cell}"),
        ("point_accuracy", N, FRAC, "labelled points: cluster vs true class accuracy (Hungarian)"),
        ("point_miou", N, FRAC, "labelled points: mIoU of clusters vs true classes (Hungarian)"),
    ],
    "06_mapping": [
        ("map_accuracy_flat", N, FRAC, "voted BEV cells whose label matches the true class map, flat-ground projection"),
        ("map_accuracy_lidar", N, FRAC, "the same, projection through LiDAR points"),
        ("conf_right_flat", N, FRAC, "mean confidence (max votes / votes) of right cells, flat"),
        ("conf_wrong_flat", N, FRAC, "mean confidence of wrong cells, flat"),
        ("conf_right_lidar", N, FRAC, "mean confidence of right cells, LiDAR"),
        ("conf_wrong_lidar", N, FRAC, "mean confidence of wrong cells, LiDAR"),
        ("n_cells_flat", I, "cells", "voted cells scored, flat"),
        ("n_cells_lidar", I, "cells", "voted cells scored, LiDAR"),
        ("counts", O, "pixels / points", "{flat | lidar: {n_in, invalid, behind, outside, unsegmented, labelled}}"),
        ("n_frames", I, "frames", "frames accumulated into the maps"),
        ("drive", S, "", "sequence mapped (a synthetic subset's new test drive)"),
        ("seeds", A, "", "[seed]: training seeds mapped"),
        ("over_seeds", O, FRAC, "{flat | lidar: {accuracy | conf_right | conf_wrong: {mean, std, min, max, n, values} over training seeds}}"),
        ("map_accuracy_flat_mean", N, FRAC, "flat-ground map accuracy, mean over seeds"),
        ("map_accuracy_lidar_mean", N, FRAC, "LiDAR map accuracy, mean over seeds"),
    ],
    "07_cross_scene": [
        ("^mean_other_(base|base_DA|BG192|BG256|BG320|random_init|handcrafted)$", N, FRAC,
         "Table II's last column: mean anchor R over the six (train X, test Y != X) pairs, per variant"),
        ("steps_per_variant", I, "steps", "training steps of every cross-scene variant"),
        ("train_seconds_total", N, "s", "wall time of all cross-scene trainings"),
        ("mean_other_ari", O, FRAC, "{variant: mean ARI over other-subset pairs}"),
        ("mean_other_miou", O, FRAC, "{variant: mean pixel mIoU over other-subset pairs}"),
        ("summary", S, "", "the sentences notebook 07 computed from the table and the intervals"),
        ("ranking", S, "", "the orderings the bootstrap intervals support"),
        ("seeds", A, "", "[seed]: training seeds per variant"),
        ("intervals", O, FRAC, "{variant: {accuracy | ari: {mean, lo, hi}}}: 95 % bootstrap over frames and seeds of "
                               "the mean over other-subset new drives"),
        ("result", O, "", "{subsets, rows, ks, seeds, sweep (validation), same_drive, intervals, train_seconds, steps, "
                          "scores: {variant: {'X->Y': {accuracy, ari, nmi, miou, <metric>_std}}}}: the whole table, "
                          "new drives"),
    ],
    "08_real_data": [
        ("available", I, "0/1", "1 when real frames were found and scored"),
        ("rugd", I, "0/1", "1 when the RUGD sample folder exists"),
        ("rellis", I, "0/1", "1 when the RELLIS-3D sample folder exists"),
        (r"^[a-z_]+\.[a-z0-9_]+\.(accuracy|ari|nmi|miou|pixel_accuracy|n_frames)$", N, "fraction 0-1 / frames",
         "<model>.<set>.<score>: model e.g. rugd_trained | synthetic_trained | random_init | handcrafted, set e.g. "
         "rugd_test (held-out sequences) | rellis; R, ARI, NMI, mIoU, pixel accuracy, frames"),
    ],
}


def _required() -> dict[str, tuple[str, ...]]:
    from .runner import EXPECTED_METRICS

    return EXPECTED_METRICS


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``metrics.json``."""
    required = _required()
    props = {}
    for nb, fields in FIELDS.items():
        p = {"type": "object", "properties": {}, "patternProperties": {}, "required": list(required.get(nb, ()))}
        for key, kind, unit, what in fields:
            spec = {"type": [kind, "null"] if kind == N else kind, "description": what + (f" [{unit}]" if unit else "")}
            (p["patternProperties"] if key.startswith("^") else p["properties"])[key] = spec
        if not p["patternProperties"]:
            del p["patternProperties"]
        props[nb] = p
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "offroadlib metrics.json",
            "description": "Per notebook, the numbers it wrote (docs/metrics.md).", "type": "object",
            "properties": props}


def _documented(nb: str, key: str) -> bool:
    return any(k == key or (k.startswith("^") and re.match(k, key)) for k, *_ in FIELDS.get(nb, []))


def undocumented(merged: Mapping[str, Any]) -> list[str]:
    """``"nb.key"`` for every top-level key of a notebook that the schema does not describe."""
    return [f"{nb}.{k}" for nb, d in merged.items() if isinstance(d, Mapping) for k in d if not _documented(nb, k)]


def check(merged: Mapping[str, Any], names: Iterable[str] = ()) -> list[str]:
    """What ``merged`` (a ``metrics.json``) breaks: schema errors, then undocumented keys; ``names``: the
    notebooks that finished and so must be present."""
    from jsonschema import Draft202012Validator

    out = [f"{n}: missing" for n in names if n not in merged]
    for e in sorted(Draft202012Validator(json_schema()).iter_errors(merged), key=lambda e: list(e.path)):
        out.append(f"{'.'.join(str(p) for p in e.path) or 'metrics.json'}: {e.message}")
    return out + [f"{k}: not in the schema (describe it in offroadlib/study/schema.py)" for k in undocumented(merged)]


def markdown() -> str:
    """The reference page ``docs/metrics.md``."""
    required = _required()
    lines = ["# `metrics.json`: the numbers a study run writes", "",
             "Generated from `offroadlib/study/schema.py` (`python -m offroadlib.study.schema`); the machine-",
             "readable form is `docs/metrics.schema.json` (JSON Schema 2020-12). The file is",
             "`{notebook: {key: value}}`, the merge of the run folder's `metrics/<notebook>.json`. Required keys",
             "(**bold**) are finite numbers every finished notebook writes; `null` (NaN, which strict JSON cannot",
             "hold) marks a number the data could not give (no masks, no LiDAR, no poses). `tests/test_study.py`",
             "checks a tiny run against this schema, undocumented keys included.", ""]
    for nb, fields in FIELDS.items():
        lines += [f"## `{nb}`", "", "| key | type | unit | meaning |", "|---|---|---|---|"]
        for key, kind, unit, what in fields:
            name = f"`{key}`" if not key.startswith("^") else f"pattern `{key}`"
            lines.append(f"| {'**' + name + '**' if key in required.get(nb, ()) else name} | {kind} | {unit} | "
                         f"{what.replace('|', '&#124;')} |")
        lines.append("")
    return "\n".join(lines)


def write_docs(root: str | Path) -> list[Path]:
    """Write ``docs/metrics.md`` and ``docs/metrics.schema.json`` under the repository ``root``."""
    from ..io import write_text

    docs = Path(root) / "docs"
    return [write_text(docs / "metrics.md", markdown()),
            write_text(docs / "metrics.schema.json", json.dumps(json_schema(), indent=1) + "\n")]


if __name__ == "__main__":  # pragma: no cover
    from .plan import REPO_ROOT

    for path in write_docs(sys.argv[1] if len(sys.argv) > 1 else REPO_ROOT):
        print(path)
