"""Notebook-shaped wiring: one function per notebook step, built on the library modules.

Nothing here re-implements the method or its scoring: anchors, centres, anchor and pixel scores,
evaluation frames and segmentation all come from :mod:`offroadlib.evaluation.evaluate`; this module wires them
with :mod:`offroadlib.method.train` the way the study uses them, so that a notebook cell is one call.
Notebooks 05-06 (LiDAR, maps): :mod:`offroadlib.study.mapping_steps`; seeds: :mod:`offroadlib.study.seeds`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..data.manifest import Manifest, load_manifest

__all__ = ["load_manifests", "subset_name", "train_config", "annotation_summary", "sample_composition",
           "anchor_similarity", "fit_and_score", "distil_student", "run_student", "save_segmentations",
           "load_segmentations"]


def load_manifests(paths: Sequence[str | Path], log=None) -> list[Manifest]:
    """Load every manifest of ``paths`` (the notebooks' ``manifests`` parameter), split by place.

    The first manifest trains: without any split it gets one from :func:`offroadlib.data.splits.auto_split`
    (by sequence, or by time blocks with a gap), the same in every notebook. The others only evaluate:
    without splits, their annotated frames are all test frames (they train nothing). ``log`` (e.g.
    ``print``) receives one line per manifest saying which split applies.

    Raises:
        OffroadError: the first manifest has too few annotated frames to split (one sentence).
    """
    from ..errors import fail
    from ..data.splits import auto_split, has_splits

    out = []
    for i, p in enumerate(paths):
        m = load_manifest(p)
        if i == 0:
            m2, note = auto_split(m)
            if m2 is None:
                raise fail(note, m.path)
            m = m2
        elif not has_splits(m):
            m2 = m.model_copy(update={"frames": [f.model_copy(update={"split": "test"}) if f.anchors else f
                                                 for f in m.frames]})
            m2._path, m = m._path, m2
            note = "no splits: every annotated frame is a test frame (this manifest trains nothing)"
        else:
            note = "splits as given"
        if log is not None:
            log(f"{Path(p).name}: {note}")
        out.append(m)
    return out


def subset_name(m: Manifest) -> str:
    """Short name of a manifest: its ``name`` field if it has one, else its folder's name."""
    return str(getattr(m, "name", None) or m.path.parent.name)


def train_config(variant: str, image_width: int, fg_size_1920: float, input_size: int, n_neg: int,
                 batch_size: int, steps: int, lr: float, tau: float, dim: int, seed: int,
                 device: str = "auto", bf16: str = "off", **extra: Any):
    """The :class:`~offroadlib.config.TrainConfig` of ``variant`` for frames ``image_width`` px wide.

    The arguments are the study parameters of the same names (:class:`~offroadlib.config.StudyParameters`).
    Pixel sizes follow the paper's convention: ``fg_size_1920`` is the clip side at 1920 px width,
    scaled to the frames (:func:`~offroadlib.config.at_width`; the background is ``bg_scale`` times the
    clip, per variant). A checkpoint is written every ``steps_per_epoch`` steps: the largest divisor of
    ``steps`` up to 50. The positive/negative centre jitter is half the clip side (the authors' code:
    +-32 px around a 64 px clip), unless ``extra`` sets it. ``bf16`` (auto / on / off) is resolved for ``device``
    (:func:`offroadlib.device.use_bf16`).

    Examples:
        >>> c = train_config("BG256", 640, 96, 64, 16, 8, 120, 1e-3, 0.07, 32, 0)
        >>> c.fg_size, c.bg_scale, c.jitter, c.steps, c.steps_per_epoch
        (32.0, 4.0, 16.0, 120, 40)
    """
    from ..config import at_width
    from ..device import resolve_device, use_bf16
    from ..method.variants import variant_config

    extra["bf16"] = use_bf16(bf16, resolve_device(device))
    spe = max(1, min(int(steps), 50))
    while steps % spe:
        spe -= 1
    fg = at_width(fg_size_1920, image_width)
    extra.setdefault("jitter", fg / 2.0)
    return variant_config(variant, fg_size=fg, input_size=int(input_size), n_neg=int(n_neg),
                          batch_size=int(batch_size), steps_per_epoch=spe, steps=int(steps), lr=float(lr),
                          tau=float(tau), dim=int(dim), seed=int(seed), device=device, **extra)


def annotation_summary(manifests: Sequence[Manifest]) -> dict[str, dict[str, float]]:
    """Per subset: frames, annotated frames per split (train, val, test) and test drive kind
    (``n_same_drive_frames``, ``n_new_drive_frames``), anchors on train frames, anchors and labels per
    train frame."""
    from ..data.splits import split_counts

    out = {}
    for m in manifests:
        train = m.frames_with_anchors("train")
        test = m.frames_with_anchors("test")
        c = split_counts(m)
        n = int(sum(len(f.anchor_labels()) for f in train))
        out[subset_name(m)] = {"n_frames": len(m.frames), "n_train_frames": len(train), "n_test_frames": len(test),
                               "n_val_frames": c["val"], "n_same_drive_frames": c["same_drive"],
                               "n_new_drive_frames": c["new_drive"],
                               "n_anchors": n, "anchors_per_frame": n / max(len(train), 1),
                               "labels_per_frame": float(np.mean([len(np.unique(f.anchor_labels())) for f in train]))
                               if train else 0.0}
    return out


def sample_composition(m: Manifest, cfg, seed: int = 0, n_neg: int = 4) -> dict[str, Any]:
    """One contrastive draw on the first training frame, composed and augmented (paper Fig. 3) exactly as
    training augments (``cfg.augment_impl``).

    Returns:
        dict: ``image (H, W, 3)``, ``centers (2 + n, 2)``, ``roles``, ``samples (2 + n, C, S, S)`` and
        ``augmented (2 + n, C, S, S)`` float in [0, 1], ``params`` (the augmentation draw), sizes.
    """
    import torch

    from ..method.augment import AugmentConfig, apply_params, draw_params
    from ..method.patches import compose, to_image_tensor
    from ..method.sampling import AnchorTable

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
    from ..evaluation.evaluate import embed_anchors, encoder_embed_fn

    s = embed_anchors(encoder_embed_fn(model, cfg), m, split)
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
            "split": split,
            "same_mean": float(np.concatenate(same).mean()), "diff_mean": float(np.concatenate(diff).mean())}


def fit_and_score(model, cfg, train: Manifest, evals: Sequence[Manifest], K: int, seed: int,
                  ks: Sequence[int] = ()) -> dict[str, Any]:
    """K-means on ``train``'s training anchors; anchor scores on its test frames and on ``evals``' test frames.

    Returns:
        dict: ``centres (K, D)``, ``train`` / ``<subset>`` score dicts (``accuracy``, ``ari``, ``nmi``,
        ``n_frames``), and ``sweep``: ``{subset: [accuracy per k in ks]}`` (centres refitted for each k).
    """
    from ..evaluation import evaluate as ev

    fn = ev.encoder_embed_fn(model, cfg)
    centres, tr = ev.train_centres(fn, train, K, seed)
    sets = {"train": tr}
    for m in evals:
        if m.frames_with_anchors("test"):
            sets[subset_name(m)] = ev.embed_anchors(fn, m, "test")
    nan = {"accuracy": math.nan, "ari": math.nan, "nmi": math.nan, "n_frames": 0}
    out: dict[str, Any] = {"centres": centres, **{subset_name(m): dict(nan) for m in evals}}
    for name, s in sets.items():
        r = ev.anchor_scores(s, centres)
        out[name] = {k: r[k] for k in ev.SCORE_KEYS}
    out["sweep"] = ev.k_sweep(tr.features, {n: s for n, s in sets.items() if n != "train"}, ks, seed)
    return out


def distil_student(model, cfg, m: Manifest, centres: np.ndarray, steps: int, seed: int, out_dir: str | Path,
                   device: str = "auto"):
    """Distil the encoder into a dense student for the fast path (issue 7): ``(student, seconds)``, or
    ``(None, 0.0)`` when ``steps`` is 0 (the fast path is then the batched exact encoder) or when the model's frame
    network alone is its embedding (:func:`~offroadlib.method.frame_net.frame_only`: no window to distil).

    The student learns the encoder's embeddings at random windows of every frame of ``m`` except the
    test frames (no labels used; see :mod:`offroadlib.inference.distill`) and is saved in ``out_dir``.
    """
    import time

    from ..inference.distill import DistillConfig, train_student

    from ..method.frame_net import frame_only

    if int(steps) <= 0 or frame_only(model):
        return None, 0.0
    t0 = time.perf_counter()
    res = train_student(model, m, DistillConfig(steps=int(steps), seed=int(seed), device=device), out_dir,
                        teacher_cfg=cfg, centres=centres, progress=False)
    return res.student, time.perf_counter() - t0


def run_student(run_dir: str | Path):
    """The student that notebook 04 distilled into ``run_dir/student``, or None."""
    from ..inference.distill import load_student

    p = Path(run_dir) / "student"
    return load_student(p) if (p / "student.safetensors").is_file() else None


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
