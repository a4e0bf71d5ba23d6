"""Real frames (notebook 08): RUGD and RELLIS-3D through the adapters, simulated anchors on grouped masks.

The RUGD sample frames are split by sequence: frames of ``test_sequences`` are held out, the rest
train an encoder (the main variant) on simulated anchors; class masks are first mapped to the shared
class groups (:mod:`offroadlib.data.adapters.groups`) so that anchors and scores use one ontology for
RUGD and RELLIS. Every model (trained on RUGD, trained on the synthetic subset, random-init,
hand-made features) is clustered on the RUGD training anchors and scored on the held-out RUGD
sequences and the RELLIS frame: anchor accuracy R, ARI, NMI, and pixel mIoU after Hungarian matching.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from ..data.manifest import Manifest, load_manifest, save_manifest
from ..errors import OffroadError

__all__ = ["available", "prepare_real", "main_name", "embed_fns", "score_real", "prepare_ycor", "prepare_rugd", "prepare_profile_data"]


def available(real_dir: str | Path) -> dict[str, bool]:
    """Which real sample folders exist under ``real_dir`` (``rugd_dev``, ``rellis3d_example``)."""
    root = Path(real_dir)
    return {"rugd": (root / "rugd_dev" / "images").is_dir(), "rellis": (root / "rellis3d_example").is_dir()}


def _with_anchors(m: Manifest, out: Path, per_frame: int, seed: int, frames: str = "all") -> Manifest:
    from ..data.adapters.simulate import simulate_manifest_anchors
    from ..data.adapters.groups import grouped_manifest

    g = grouped_manifest(m, None, out / "grouped")
    new, _ = simulate_manifest_anchors(g, per_frame, seed, None, frames)
    path = Path(g.path)
    save_manifest(new, path)
    return load_manifest(path)


def prepare_real(real_dir: str | Path, out_dir: str | Path, test_sequences: Sequence[str], per_frame: int = 20,
                 seed: int = 0) -> dict[str, Manifest]:
    """Import RUGD (sequences ``test_sequences`` -> split ``test``) and RELLIS, group their masks, simulate
    anchors on every frame. Returns ``{"rugd": manifest, "rellis": manifest}`` (those available)."""
    from ..data.adapters.rellis3d import import_rellis3d
    from ..data.adapters.rugd import import_rugd

    root, out = Path(real_dir), Path(out_dir)
    have = available(root)
    res = {}
    if have["rugd"]:
        m = import_rugd(root / "rugd_dev", out / "rugd", test_sequences=tuple(test_sequences))
        res["rugd"] = _with_anchors(m, out / "rugd", per_frame, seed)
    if have["rellis"]:
        m = import_rellis3d(root / "rellis3d_example", out / "rellis")
        res["rellis"] = _with_anchors(m, out / "rellis", per_frame, seed)
    return res


def main_name(m: Manifest) -> str:
    """The score key of the study's main model trained on ``m``: ``synthetic_trained``, ``ycor_trained``, ..."""
    import re

    return re.sub(r"[^a-z0-9]+", "_", str(m.dataset or "main").lower()).strip("_") + "_trained"


def embed_fns(rugd_model, rugd_cfg, synth_model, synth_cfg, synth_width: int, width: int, K: int,
              train: Manifest, seed: int, main_name: str = "synthetic_trained") -> dict[str, tuple[Any, Any]]:
    """``{name: (embed_fn, cfg)}``: RUGD-trained, the main model (``main_name``; trained on frames
    ``synth_width`` wide, its clip rescaled to ``width`` so it covers the same share of the image),
    random-init and hand-made features."""
    from ..evaluation import evaluate as ev

    scfg = dataclasses.replace(synth_cfg, fg_size=synth_cfg.fg_size * width / synth_width)
    base = ev.fitted_baselines(rugd_cfg, train, K, seed)
    return {"rugd_trained": (ev.encoder_embed_fn(rugd_model, rugd_cfg), rugd_cfg),
            main_name: (ev.encoder_embed_fn(synth_model, scfg), scfg),
            "random_init": (base["random_init"][0], rugd_cfg), "handcrafted": (base["handcrafted"][0], rugd_cfg)}


def score_real(fns: dict[str, tuple[Any, Any]], train: Manifest, evals: dict[str, tuple[Manifest, Optional[str]]],
               K: int, seed: int, stride_1920: int = 24, segmentation_path: str = "fast") -> dict[str, dict]:
    """Per model and eval set: K-means on ``train``'s training anchors, then R / ARI / NMI of the eval
    anchors and Hungarian pixel mIoU / accuracy of the eval frames' segmentations
    (:func:`offroadlib.evaluation.evaluate.score_models`).

    Args:
        evals: ``{name: (manifest, split)}`` (split None: every annotated frame).
        stride_1920: segmentation stride at 1920 px width, scaled to each image; clip, background and
            window scale from ``train``'s width to each eval manifest's (the RELLIS frame is 1920 px wide).
    Returns:
        ``{model: {eval set: {accuracy, ari, nmi, n_frames, miou, pixel_accuracy, segs, frames}}}``.
    """
    from ..evaluation import evaluate as ev

    models = {name: (fn, ev.train_centres(fn, train, K, seed)[0]) for name, (fn, _cfg) in fns.items()}
    strides = {e: max(1, int(round(stride_1920 * m.calibration.width / 1920))) for e, (m, _s) in evals.items()}
    evals = {e: (m, s) for e, (m, s) in evals.items() if m.frames_with_anchors(s)}
    out = ev.score_models(models, evals, K, n_seg=None, stride=strides, path=segmentation_path, seed=seed, keep=True,
                          train_width=train.calibration.width)  # clip, background, window scale per manifest
    for d in out.values():
        for r in d.values():
            r.pop("anchors", None)
    return out


def flat_scores(scores: dict[str, dict]) -> dict[str, float]:
    """``{"<model>.<set>.<metric>": value}`` of the scalar scores only (for metrics.json): the
    segmentations, frame lists and ``per_frame`` anchor rows stay out."""
    return {f"{mo}.{e}.{k}": (float(v) if v is not None else math.nan)
            for mo, d in scores.items() for e, r in d.items() for k, v in r.items()
            if v is None or (isinstance(v, numbers.Real) and not isinstance(v, bool))}


def _annotate(g: Manifest, per_frame: int, seed: int, annotated_fraction: Optional[float]) -> Manifest:
    """Simulated anchors on every val / test frame and on ``annotated_fraction`` of ALL frames, drawn
    from the train split (None: every train frame); the other train frames stay unlabelled."""
    import numpy as np

    from ..data.adapters.simulate import simulate_manifest_anchors

    new, _ = simulate_manifest_anchors(g, per_frame, seed, None, "all")
    train = [f for f in new.frames if f.split == "train"]
    if annotated_fraction is not None:
        n = max(2, int(round(annotated_fraction * len(new.frames))))
        keep = set(np.random.default_rng(seed).choice(len(train), min(n, len(train)), replace=False).tolist())
        for i, f in enumerate(train):
            if i not in keep:
                f.anchors = []
    save_manifest(new, Path(g.path))
    return load_manifest(Path(g.path))


def prepare_ycor(real_dir: str | Path, out_dir: str | Path, annotated_fraction: float = 0.1, per_frame: int = 20,
                 val_fraction: float = 0.2, test_fraction: float = 0.2, seed: int = 0) -> Optional[Manifest]:
    """YCOR (``real_dir/ycor_dev``) as a grouped, annotated manifest: train / val / test by near-duplicate
    group, simulated anchors (20 clicks) on ``annotated_fraction`` of the frames (all from train) and
    on every val / test frame, written to ``out_dir/grouped/ycor/`` (the study names it ``ycor``). None
    when the folder is absent."""
    from ..data.adapters.groups import grouped_manifest
    from ..data.adapters.ycor import import_ycor

    root = Path(real_dir) / "ycor_dev"
    if not (root / "images").is_dir():
        return None
    m = import_ycor(root, Path(out_dir) / "ycor", val_fraction, test_fraction, seed)
    return _annotate(grouped_manifest(m, None, Path(out_dir) / "grouped" / "ycor"), per_frame, seed,
                     annotated_fraction)


def prepare_rugd(real_dir: str | Path, out_dir: str | Path, val_sequences: Sequence[str],
                 test_sequences: Sequence[str], per_frame: int = 20, seed: int = 0) -> Optional[Manifest]:
    """RUGD (``real_dir/rugd_dev``) as a grouped manifest split by sequence (val / test / the rest train),
    simulated anchors on every frame (the sample has too few frames to leave any unlabelled)."""
    from ..data.adapters.groups import grouped_manifest
    from ..data.adapters.rugd import import_rugd

    if not available(real_dir)["rugd"]:
        return None
    m = import_rugd(Path(real_dir) / "rugd_dev", Path(out_dir) / "rugd",
                    test_sequences=tuple(val_sequences) + tuple(test_sequences))
    for f in m.frames:
        if f.sequence in set(val_sequences):
            f.split = "val"
    save_manifest(m, Path(m.path))
    return _annotate(grouped_manifest(load_manifest(Path(m.path)), None, Path(out_dir) / "grouped" / "rugd"),
                     per_frame, seed, None)


def prepare_profile_data(data_cfg: dict[str, Any], data_dir: str | Path, log: Callable[[str], None] = print) -> list[Path]:
    """The real profile's manifests (``data.source: real``): YCOR split by near-duplicate group with the
    simulated annotator on ``annotated_fraction`` of its frames, then RUGD split by sequence, both
    imported from ``data.real_data_dir`` into ``data_dir/real/`` (:mod:`offroadlib.study.real_data`).

    Returns:
        ``[ycor manifest, rugd manifest]`` (RUGD only when its sample folder exists).
    Raises:
        OffroadError: the YCOR sample folder is absent (one sentence naming where it was looked for).
    """
    real_dir = Path(str(data_cfg.get("real_data_dir", "../shared/data"))).resolve()
    out_dir = Path(data_dir) / "real"
    t0 = time.perf_counter()
    seed, per_frame = int(data_cfg.get("seed", 0)), int(data_cfg.get("per_frame", 20))
    ycor = prepare_ycor(real_dir, out_dir, float(data_cfg.get("annotated_fraction", 0.1)), per_frame, seed=seed)
    if ycor is None:
        raise OffroadError(f"the real profile needs the YCOR sample folder {real_dir / 'ycor_dev'} (images/, masks/, "
                           "split.csv); set data.real_data_dir to where it lies")
    paths = [Path(ycor.path)]
    rugd = prepare_rugd(real_dir, out_dir, data_cfg.get("rugd_val_sequences") or [],
                        data_cfg.get("rugd_test_sequences") or [], per_frame, seed)
    if rugd is not None:
        paths.append(Path(rugd.path))
    log(f"data real: {'ycor, rugd' if rugd is not None else 'ycor'} from {real_dir} in {time.perf_counter() - t0:.1f} s"
        + ("" if rugd is not None else " (no RUGD sample folder: cross-dataset scores on YCOR only)"))
    return paths
