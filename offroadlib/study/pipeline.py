"""Thin glue the notebooks call: one function per notebook step, built on the library modules.

Nothing here re-implements the method; it wires :mod:`offroadlib.train`, :mod:`offroadlib.embed`,
:mod:`offroadlib.cluster`, :mod:`offroadlib.metrics`, :mod:`offroadlib.segment` and the baselines
together the way the study uses them, so that a notebook cell is one call.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ..manifest import Manifest, load_manifest

__all__ = ["load_manifests", "subset_name", "train_config", "annotation_summary", "sample_composition",
           "anchor_similarity", "anchor_scores", "fit_and_score", "k_sweep", "model_embed_fn",
           "segment_frames", "pixel_scores", "eval_frames"]


def load_manifests(paths: Sequence[str | Path]) -> list[Manifest]:
    """Load every manifest of ``paths`` (the notebooks' ``manifests`` parameter)."""
    return [load_manifest(p) for p in paths]


def subset_name(m: Manifest) -> str:
    """Short name of a manifest: its ``name`` field if it has one, else its folder's name."""
    return str(getattr(m, "name", None) or m.path.parent.name)


def train_config(variant: str, image_width: int, fg_size_1920: float, input_size: int, n_neg: int,
                 batch_size: int, steps: int, lr: float, tau: float, dim: int, seed: int,
                 device: str = "auto", **extra: Any):
    """The :class:`~offroadlib.config.TrainConfig` of ``variant`` for frames ``image_width`` px wide.

    The arguments are the study parameters of the same names (:class:`~offroadlib.config.StudyParameters`).
    Pixel sizes follow the paper's convention: ``fg_size_1920`` is the clip side at 1920 px width,
    scaled to the frames (:func:`~offroadlib.config.at_width`; the background is ``bg_scale`` times the
    clip, per variant). A checkpoint is written every ``steps_per_epoch`` steps: the largest divisor of
    ``steps`` up to 50. The positive/negative centre jitter is half the clip side (the authors' code:
    +-32 px around a 64 px clip), unless ``extra`` sets it.

    Examples:
        >>> c = train_config("BG256", 640, 96, 64, 16, 8, 120, 1e-3, 0.07, 32, 0)
        >>> c.fg_size, c.bg_scale, c.jitter, c.steps, c.steps_per_epoch
        (32.0, 4.0, 16.0, 120, 40)
    """
    from ..config import at_width
    from ..variants import variant_config

    spe = max(1, min(int(steps), 50))
    while steps % spe:
        spe -= 1
    fg = at_width(fg_size_1920, image_width)
    extra.setdefault("jitter", fg / 2.0)
    return variant_config(variant, fg_size=fg, input_size=int(input_size), n_neg=int(n_neg),
                          batch_size=int(batch_size), steps_per_epoch=spe, steps=int(steps), lr=float(lr),
                          tau=float(tau), dim=int(dim), seed=int(seed), device=device, **extra)


def annotation_summary(manifests: Sequence[Manifest]) -> dict[str, dict[str, float]]:
    """Per subset: frames, train / test frames, anchors on train frames, mean anchors per train frame."""
    out = {}
    for m in manifests:
        train = m.frames_with_anchors("train")
        test = m.frames_with_anchors("test")
        n = int(sum(len(f.anchor_labels()) for f in train))
        out[subset_name(m)] = {"n_frames": len(m.frames), "n_train_frames": len(train), "n_test_frames": len(test),
                               "n_anchors": n, "anchors_per_frame": n / max(len(train), 1),
                               "labels_per_frame": float(np.mean([len(np.unique(f.anchor_labels())) for f in train]))
                               if train else 0.0}
    return out


def eval_frames(m: Manifest, n: Optional[int] = None) -> list:
    """Frames of split ``test`` (``n`` of them, evenly spread over the drive); frames without a split
    when the manifest has no test frame (never training frames)."""
    frames = [f for f in m.frames if f.split == "test"] or [f for f in m.frames if f.split is None]
    if n is not None and len(frames) > n:
        frames = [frames[i] for i in np.linspace(0, len(frames) - 1, n).round().astype(int)]
    return frames


def sample_composition(m: Manifest, cfg, seed: int = 0, n_neg: int = 4) -> dict[str, Any]:
    """One contrastive draw on the first training frame, composed and augmented (paper Fig. 3) exactly as
    training augments (``cfg.augment_impl``).

    Returns:
        dict: ``image (H, W, 3)``, ``centers (2 + n, 2)``, ``roles``, ``samples (2 + n, C, S, S)`` and
        ``augmented (2 + n, C, S, S)`` float in [0, 1], ``params`` (the augmentation draw), sizes.
    """
    import torch

    from ..augment import AugmentConfig, apply_params, draw_params
    from ..patches import compose, to_image_tensor
    from ..sampling import AnchorTable

    f = m.frames_with_anchors("train")[0]
    table = AnchorTable([f.anchor_boxes()], [f.anchor_labels()])
    d = table.draw(1, n_neg, cfg.jitter, np.random.default_rng(seed))
    img = m.load_image(f)
    c = torch.as_tensor(d.centers[0], dtype=torch.float32)
    x = compose(to_image_tensor(img)[None], c, torch.zeros(len(c), dtype=torch.long), cfg.fg_size,
                cfg.bg_scale if cfg.bg_scale else 4.0, cfg.input_size)
    params = draw_params(len(c), cfg.augment or AugmentConfig(), torch.Generator().manual_seed(seed))
    return {"image": img, "centers": d.centers[0], "roles": ["query", "positive"] + ["negative"] * n_neg,
            "samples": x.numpy(), "augmented": apply_params(x, params, cfg.augment_impl).numpy(),
            "params": {k: v.tolist() for k, v in params.items()}, "fg_size": cfg.fg_size,
            "bg_size": cfg.fg_size * (cfg.bg_scale or 4.0), "frame": f.id}


def anchor_similarity(model, m: Manifest, cfg, split: str = "test") -> dict[str, Any]:
    """Cosine similarity between encoded anchors (paper Fig. 6), per frame of ``split``.

    Returns:
        dict: ``image``, ``boxes (N, 4)``, ``sims (N,)`` of the first frame's query (its anchor 0),
        ``query``; and over every frame of ``split``: ``same_mean`` / ``diff_mean`` (mean similarity of
        pairs with the same / a different label, pairs i != j on one frame).
    """
    from ..embed import embed_anchors

    s = embed_anchors(model, m, cfg, split)
    same, diff = [], []
    for k in np.unique(s.frame_index):  # per frame (pairs only within a frame)
        sel = s.frame_index == k
        z, lab = s.features[sel], s.labels[sel]
        sim = z @ z.T
        eq = lab[:, None] == lab[None, :]
        off = ~np.eye(len(lab), dtype=bool)
        same.append(sim[eq & off]), diff.append(sim[~eq])
    f0 = m.frame(str(s.frame_ids[0]))
    sel = s.frame_index == s.frame_index[0]
    z = s.features[sel]
    return {"image": m.load_image(f0), "boxes": f0.anchor_boxes(), "sims": z @ z[0], "query": 0, "frame": f0.id,
            "same_mean": float(np.concatenate(same).mean()), "diff_mean": float(np.concatenate(diff).mean())}


def anchor_scores(features: np.ndarray, labels: np.ndarray, frame_index: np.ndarray, centres: np.ndarray) -> dict:
    """Assign anchors to ``centres`` and score them per frame (R, ARI, NMI means)."""
    from ..cluster import assign
    from ..metrics import per_frame_anchor_scores

    lab, _, _ = assign(features, centres)
    r = per_frame_anchor_scores(labels, np.asarray(lab), frame_index)
    return {k: r[k] for k in ("accuracy", "ari", "nmi", "n_frames")}


def fit_and_score(model, cfg, train: Manifest, evals: Sequence[Manifest], K: int, seed: int,
                  ks: Sequence[int] = ()) -> dict[str, Any]:
    """K-means on ``train``'s training anchors; anchor scores on its test frames and on ``evals``' test frames.

    Returns:
        dict: ``centres (K, D)``, ``train`` / ``<subset>`` score dicts (``accuracy``, ``ari``, ``nmi``),
        and ``sweep``: ``{subset: [accuracy per k in ks]}`` (centres refitted for each k).
    """
    from ..cluster import fit_centres
    from ..embed import embed_anchors

    tr = embed_anchors(model, train, cfg, "train")
    sets = {"train": tr}
    for m in evals:
        if m.frames_with_anchors("test"):
            sets[subset_name(m)] = embed_anchors(model, m, cfg, "test")
    centres = fit_centres(tr.features, K, seed)
    nan = {"accuracy": math.nan, "ari": math.nan, "nmi": math.nan, "n_frames": 0}
    out: dict[str, Any] = {"centres": centres, **{subset_name(m): dict(nan) for m in evals}}
    for name, s in sets.items():
        out[name] = anchor_scores(s.features, s.labels, s.frame_index, centres)
    out["sweep"] = k_sweep(tr.features, {n: s for n, s in sets.items() if n != "train"}, ks, seed)
    return out


def k_sweep(train_features: np.ndarray, sets: dict[str, Any], ks: Sequence[int], seed: int) -> dict[str, list]:
    """Anchor accuracy of each anchor set in ``sets`` for K-means fitted with each k of ``ks`` (Fig. 7)."""
    from ..cluster import fit_centres

    out: dict[str, list] = {n: [] for n in sets}
    for k in ks:  # one K-means per k
        c = fit_centres(train_features, int(k), seed)
        for n, s in sets.items():
            out[n].append(anchor_scores(s.features, s.labels, s.frame_index, c)["accuracy"])
    return out


def model_embed_fn(model, cfg):
    """An :data:`~offroadlib.segment.EmbedFn` of a trained encoder (``.fg_size``, ``.model``, ``.cfg`` set)."""
    from ..evaluate import encoder_embed_fn

    return encoder_embed_fn(model, cfg)


def segment_frames(embed_fn, m: Manifest, frames: Sequence, centres: np.ndarray, stride: int,
                   path: str = "fast", roi: str = "bottom_half", student=None) -> list:
    """Segment ``frames`` of ``m`` with ``centres``; one :class:`~offroadlib.segment.Segmentation` per frame.

    ``path="exact"``: :func:`~offroadlib.segment.segment_exact` with ``embed_fn`` (one window per block).
    ``path="fast"``: with a distilled ``student``, :func:`offroadlib.dense.segment_fast` (one pass per
    image); without one, for an encoder's embed function, the batched exact path
    :func:`offroadlib.dense.exact_embed_fn` (same labels as exact, faster); other embed functions
    (hand-made features) always run exact.
    """
    from ..segment import segment_exact

    if path not in ("fast", "exact"):
        from ..errors import fail

        raise fail(f"segmentation_path must be 'fast' or 'exact', got '{path}'")
    fg_size = int(getattr(embed_fn, "fg_size", 32))
    fn = embed_fn
    if path == "fast" and student is None and hasattr(embed_fn, "model"):
        from ..dense import exact_embed_fn

        fn = exact_embed_fn(embed_fn.model, embed_fn.cfg)
    out = []
    for f in frames:  # one segmentation per frame
        img = m.load_image(f)
        if path == "fast" and student is not None:
            from ..dense import segment_fast

            out.append(segment_fast(student, img, centres, roi=roi, stride=stride, fg_size=fg_size))
        else:
            out.append(segment_exact(fn, img, centres, roi=roi, stride=stride, fg_size=fg_size))
    return out


def distil_student(model, cfg, m: Manifest, centres: np.ndarray, steps: int, seed: int, out_dir: str | Path,
                   device: str = "auto"):
    """Distil the encoder into a dense student for the fast path (issue 7): ``(student, seconds)``, or
    ``(None, 0.0)`` when ``steps`` is 0 (the fast path is then the batched exact encoder).

    The student learns the encoder's embeddings at random windows of every frame of ``m`` except the
    test frames (no labels used; see :mod:`offroadlib.distill`) and is saved in ``out_dir``.
    """
    import time

    from ..distill import DistillConfig, train_student

    if int(steps) <= 0:
        return None, 0.0
    t0 = time.perf_counter()
    res = train_student(model, m, DistillConfig(steps=int(steps), seed=int(seed), device=device), out_dir,
                        teacher_cfg=cfg, centres=centres, progress=False)
    return res.student, time.perf_counter() - t0


def run_student(run_dir: str | Path):
    """The student that notebook 04 distilled into ``run_dir/student``, or None."""
    from ..distill import load_student

    p = Path(run_dir) / "student"
    return load_student(p) if (p / "student.safetensors").is_file() else None


def pixel_scores(segs: Sequence, masks: Sequence[np.ndarray], ignore_ids: Sequence[int] = (),
                 n_pred: Optional[int] = None, max_pixels: int = 200_000, seed: int = 0) -> dict[str, float]:
    """Hungarian mIoU and pixel accuracy (one matching over all frames), ARI and NMI of segmented pixels.
    All NaN when a frame has no mask (``masks`` entry None)."""
    from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

    from ..metrics import hungarian_scores

    if not segs or any(g is None for g in masks):
        return {"miou": math.nan, "pixel_accuracy": math.nan, "ari": math.nan, "nmi": math.nan}
    preds = [np.asarray(s.labels) for s in segs]
    valid = [np.asarray(s.valid) & ~np.isin(g, list(ignore_ids)) for s, g in zip(segs, masks)]
    h = hungarian_scores(preds, list(masks), ignore_ids=ignore_ids, valid=valid, n_pred=n_pred)
    p = np.concatenate([a[v] for a, v in zip(preds, valid)])
    g = np.concatenate([np.asarray(b)[v] for b, v in zip(masks, valid)])
    if p.size > max_pixels:
        pick = np.random.default_rng(seed).choice(p.size, max_pixels, replace=False)
        p, g = p[pick], g[pick]
    return {"miou": float(h["miou"]), "pixel_accuracy": float(h["accuracy"]),
            "ari": float(adjusted_rand_score(g, p)) if p.size else math.nan,
            "nmi": float(normalized_mutual_info_score(g, p)) if p.size else math.nan}


# --- segmentation baselines, LiDAR analysis, mapping (notebooks 04-06) ----------------------------
def masks_of(m: Manifest, frames: Sequence) -> list[Optional[np.ndarray]]:
    """Ground-truth masks of ``frames`` (None for a frame without one)."""
    return [m.load_mask(f) if f.mask else None for f in frames]


def fn_centres(embed_fn, m: Manifest, K: int, seed: int) -> np.ndarray:
    """K-means centres ``(K, D)`` of ``embed_fn`` features of ``m``'s training anchors (baseline pipelines)."""
    from ..cluster import fit_centres
    from ..patches import box_centers

    frames = m.frames_with_anchors("train")
    z = np.concatenate([embed_fn(m.load_image(f), box_centers(f.anchor_boxes())) for f in frames])
    return fit_centres(z, K, seed)


def baselines(cfg, m: Manifest, K: int, seed: int) -> dict[str, tuple[Any, np.ndarray]]:
    """The two baselines, each as ``(embed_fn, centres)`` fitted on ``m``'s training anchors:
    ``random_init`` (the same encoder, untrained) and ``handcrafted`` (Lab + LBP window statistics)."""
    from ..baselines import handcrafted_embed_fn, random_encoder
    from ..patches import box_centers

    rnd = model_embed_fn(random_encoder(cfg, seed), cfg)
    hand = handcrafted_embed_fn(cfg.fg_size, cfg.bg_scale)
    frames = m.frames_with_anchors("train")
    hand.fit([m.load_image(f) for f in frames], [box_centers(f.anchor_boxes()) for f in frames])
    hand.fg_size = int(round(cfg.fg_size))
    return {"random_init": (rnd, fn_centres(rnd, m, K, seed)), "handcrafted": (hand, fn_centres(hand, m, K, seed))}


def lidar_heights(m: Manifest, frames: Sequence, segs: Sequence, cell: float = 0.5) -> dict[str, Any]:
    """Label transfer image -> LiDAR on each frame, then per-cluster and per-true-class height statistics.

    Statistics are computed per frame (each scan in its own LiDAR frame, local ground per scan) and
    concatenated over frames. Returns ``clusters`` / ``classes`` ({id: stats}), the summed transfer
    ``counts``, and ``point_scores`` (Hungarian accuracy / mIoU of point clusters vs point classes).
    """
    from ..geometry import camera_model
    from ..lidar import height_stats, transfer_labels
    from ..metrics import hungarian_scores

    cam = camera_model(m.calibration)
    per_c: dict[int, list] = {}
    per_t: dict[int, list] = {}
    counts: dict[str, int] = {}
    preds, trues = [], []
    for f, s in zip(frames, segs):  # one scan per frame
        pts = m.load_lidar(f)
        tr = transfer_labels(pts, s, cam)
        for k, v in tr.counts.items():
            counts[k] = counts.get(k, 0) + int(v)
        ok = tr.labelled
        truth = m.load_lidar_labels(f, len(pts)) if f.lidar_labels else None
        for store, lab in ((per_c, np.where(ok, tr.labels, -1)),
                           (per_t, None if truth is None else np.where(ok, truth, -1))):
            if lab is None:
                continue
            for i, st in height_stats(pts, lab, cell=cell).items():
                store.setdefault(i, []).append(st)
        if truth is not None:
            preds.append(tr.labels[ok]), trues.append(truth[ok])

    def merge(store: dict[int, list]) -> dict[int, dict[str, Any]]:
        return {i: {k: np.concatenate([s[k] for s in v]) if k in ("height", "cell_mean", "cell_var")
                    else int(sum(s[k] for s in v)) for k in v[0]} for i, v in sorted(store.items())}

    ign = [i for i in m.ignore_ids]
    if not frames:
        return {"clusters": {}, "classes": {}, "counts": {"n_in": 0, "labelled": 0},
                "point_scores": {"accuracy": math.nan, "miou": math.nan}}
    ps = hungarian_scores(np.concatenate(preds)[None], np.concatenate(trues)[None], ignore_ids=ign) if preds else {}
    return {"clusters": merge(per_c), "classes": merge(per_t), "counts": counts,
            "point_scores": {"accuracy": float(ps.get("accuracy", math.nan)), "miou": float(ps.get("miou", math.nan))}}


def mapping_frames(m: Manifest) -> tuple[list, np.ndarray, str]:
    """Frames to map and their poses ``(F, 4, 4)``: every frame with a pose; without any pose, the middle
    frame alone at the identity pose (an ego-centred single-frame map). Also a one-line note."""
    posed = [f for f in m.frames if f.pose is not None]
    if posed:
        return posed, np.stack([m.pose(f) for f in posed]), f"{len(posed)} of {len(m.frames)} frames have a pose"
    f = m.frames[len(m.frames) // 2]
    return [f], np.eye(4)[None], f"no frame has a pose: frame {f.id} alone is mapped, around the vehicle"


def build_maps(m: Manifest, frames: Sequence, segs: Sequence, n_labels: int, cell: float, margin: float,
               keep_points: bool = True, poses: Optional[np.ndarray] = None) -> dict[str, Any]:
    """Accumulate the drive into BEV maps in flat-ground and LiDAR modes (paper III-E).

    The grid covers every pose plus ``margin`` metres. ``poses`` ``(F, 4, 4)`` default to the
    manifest's. Returns ``flat`` and ``lidar`` :class:`~offroadlib.mapping.SemanticMap` objects and
    per-mode vote ``counts`` (``lidar`` empty when no frame has a scan).
    """
    from ..mapping import BevGrid, SemanticMap

    poses = np.stack([m.pose(f) for f in frames]) if poses is None else np.asarray(poses)
    lo, hi = poses[:, :2, 3].min(0) - margin / 2, poses[:, :2, 3].max(0) + margin / 2
    grid = BevGrid(tuple(hi - lo), cell, tuple(lo))
    maps = {"flat": SemanticMap(grid, n_labels), "lidar": SemanticMap(grid, n_labels, keep_points=keep_points)}
    counts: dict[str, dict[str, int]] = {"flat": {}, "lidar": {}}
    for f, s, pose in zip(frames, segs, poses):  # one frame at a time, as a vehicle would
        c = {"flat": maps["flat"].add_frame_flat(s, m.calibration, pose, stride=2, max_range=margin / 2)}
        if f.lidar:
            c["lidar"] = maps["lidar"].add_frame_lidar(s, m.load_lidar(f), m.calibration, pose).counts
        for mode, cc in c.items():
            for k, v in cc.items():
                counts[mode][k] = counts[mode].get(k, 0) + int(v)
    return {"flat": maps["flat"], "lidar": maps["lidar"], "counts": counts}


def map_scores(maps: dict[str, Any], m: Manifest) -> dict[str, dict[str, Any]]:
    """Score the flat and LiDAR maps against the manifest's ground-truth class map (Hungarian matching);
    NaN scores when the manifest has no ground-truth map."""
    from ..io import read_mask
    from ..mapping import score_map

    if m.ground_truth_map is None:
        return {mode: {"accuracy": math.nan, "n_cells": 0, "conf_right": math.nan, "conf_wrong": math.nan}
                for mode in ("flat", "lidar")}
    gt = read_mask(m.resolve(m.ground_truth_map.path))
    return {mode: score_map(maps[mode], gt, m.ground_truth_map, mapping="hungarian", ignore_ids=m.ignore_ids)
            for mode in ("flat", "lidar")}


def truth_map_crop(m: Manifest, grid) -> np.ndarray:
    """The ground-truth class map resampled onto ``grid`` ``(H, W)`` int (-1 outside the truth)."""
    from ..io import read_mask
    from ..mapping import BevGrid

    gt = read_mask(m.resolve(m.ground_truth_map.path))
    meta = m.ground_truth_map
    tg = BevGrid((gt.shape[1] * meta.resolution, gt.shape[0] * meta.resolution), meta.resolution, meta.origin)
    flat, ok = tg.index(grid.centers().reshape(-1, 2))
    return np.where(ok, gt.ravel()[np.where(ok, flat, 0)], -1).reshape(grid.shape)


def save_segmentations(folder: str | Path, frames: Sequence, segs: Sequence) -> list[Path]:
    """Write ``<folder>/<frame id>.npz`` (labels, similarity, valid) per frame; return the paths."""
    from ..io import write_npz

    return [write_npz(Path(folder) / f"{f.id}.npz", labels=np.asarray(s.labels), similarity=np.asarray(s.similarity),
                      valid=np.asarray(s.valid)) for f, s in zip(frames, segs)]


def load_segmentations(folder: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """``{frame id: {"labels", "similarity", "valid"}}`` written by :func:`save_segmentations`."""
    out = {}
    for p in sorted(Path(folder).glob("*.npz")):
        with np.load(p, allow_pickle=False) as z:
            out[p.stem] = {k: z[k] for k in ("labels", "similarity", "valid")}
    return out
