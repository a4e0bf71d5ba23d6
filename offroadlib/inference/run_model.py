"""A trained run folder as a segmenter: its encoder, its K-means centres, its dense student.

The run-folder contract: ``RUN/model/`` (loadable by :func:`offroadlib.method.checkpoint.load_model`) and
``RUN/clusters/centres.npz`` (:func:`offroadlib.method.cluster.save_centres`), whether the study or
``train`` wrote it. Pixel sizes of a model (clip ``fg_size``, background) are pixels of the frames
it was trained on; applied to frames of another width they scale with the width (the paper's
64 px clip at 1920 px). The training width is read from the centres' or the model's metadata
(``image_width``), else derived from the clip the run was configured with at 1920 px width
(``RUN/recipe.json``'s ``clip_1920``, written by ``train --profile``, or ``RUN/config.yaml``'s
``fg_size_1920`` / ``clip_1920``, written by the study): width = ``fg_size * 1920 / clip_1920``. A run
with none of these is taken to match the frames it segments (said once).

The fast path needs a dense student distilled for the clip size it will see. The first
:func:`student_for` call for a clip size distils one on the frames it is given (no labels used;
test frames excluded) and saves it next to the model: ``RUN/student/`` (the notebooks' place) when
the clip is the model's own, else ``RUN/student_<clip>px/``; later calls load it.

Examples:
    >>> default_stride(640), default_stride(1920), default_stride(320)
    (3, 9, 2)
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..errors import fail

__all__ = ["RunModel", "load_run", "default_stride", "scaled_config", "student_for", "build_segmenter"]


def default_stride(width: int) -> int:
    """The paper's 3 px stride at 640 px width, scaled to ``width`` (at least 1)."""
    return max(1, int(round(3 * int(width) / 640)))


@dataclass
class RunModel:
    """``model`` (UnitEncoder, eval), ``cfg`` (TrainConfig), ``centres (K, D)``, ``train_width`` (px or None)."""

    path: Path
    model: Any
    cfg: Any
    centres: np.ndarray
    meta: dict
    train_width: Optional[int]

    @property
    def k(self) -> int:
        return int(len(self.centres))

    def scale_for(self, width: int) -> float:
        """Factor from the model's pixels to frames ``width`` px wide (1 when the training width is unknown)."""
        return 1.0 if not self.train_width else float(width) / float(self.train_width)

    def config_for(self, width: int):
        """The TrainConfig with its pixel sizes scaled to frames ``width`` px wide."""
        return scaled_config(self.cfg, self.scale_for(width))


def scaled_config(cfg, scale: float):
    """``cfg`` with ``fg_size`` and ``jitter`` multiplied by ``scale`` (``bg_scale`` is relative: unchanged)."""
    if abs(scale - 1.0) < 1e-9:
        return cfg
    return dataclasses.replace(cfg, fg_size=float(cfg.fg_size) * scale, jitter=float(cfg.jitter) * scale)


def _width_from(meta: Any) -> Optional[int]:
    if not isinstance(meta, dict):
        return None
    for key in ("image_width", "train_image_width"):
        if isinstance(meta.get(key), (int, float)) and meta[key] > 0:
            return int(meta[key])
    size = meta.get("image_size")
    if isinstance(size, (list, tuple)) and len(size) == 2 and isinstance(size[0], (int, float)) and size[0] > 0:
        return int(size[0])
    return None


def _width_from_clip(run: Path, fg_size: float) -> Optional[int]:
    """Training width from the run's clip at 1920 px (recipe.json or config.yaml), None when unknown."""
    from ..io import read_json, read_yaml

    clip = None
    try:
        if (run / "recipe.json").is_file():
            rec = read_json(run / "recipe.json")
            clip = (rec.get("recipe") or {}).get("clip_1920") if isinstance(rec, dict) else None
        if clip is None and (run / "config.yaml").is_file():
            cfg = read_yaml(run / "config.yaml")
            par = cfg.get("parameters", {}) if isinstance(cfg, dict) else {}
            clip = par.get("clip_1920", par.get("fg_size_1920")) if isinstance(par, dict) else None
    except Exception:  # noqa: BLE001  (a side record we cannot read: the width stays unknown)
        return None
    if not isinstance(clip, (int, float)) or not clip > 0:
        return None
    return int(round(float(fg_size) * 1920.0 / float(clip)))


def load_run(run: str | Path, device: str = "cpu") -> RunModel:
    """Load ``RUN/model`` and ``RUN/clusters/centres.npz``.

    Raises:
        OffroadError: the folder, the model or the centres are missing or malformed, or the centres'
            dimension is not the model's.
    """
    from ..method.checkpoint import load_model
    from ..method.cluster import load_centres
    from ..io import read_json

    run = Path(run)
    if not run.is_dir():
        raise fail("run folder not found (it needs model/ and clusters/centres.npz)", run, None, "--model")
    mdir = run / "model"
    if not ((mdir / "model.safetensors").is_file() or (mdir / "checkpoint.pt").is_file()):
        raise fail("no trained model (model/model.safetensors or model/checkpoint.pt); train one with "
                   "'python -m offroadlib train'", mdir, None, "--model")
    model, cfg = load_model(mdir, device)
    cpath = run / "clusters" / "centres.npz"
    if not cpath.is_file():
        raise fail("no cluster centres: the run folder needs clusters/centres.npz (train --k K writes it)",
                   cpath, None, "--model")
    centres, cmeta = load_centres(cpath)
    if centres.shape[1] != model.embed_dim:
        raise fail(f"centres have dimension {centres.shape[1]}, the model embeds in {model.embed_dim}", cpath, None,
                   "centres")
    mmeta = read_json(mdir / "model.json") if (mdir / "model.json").is_file() else {}
    width = _width_from(cmeta) or _width_from(mmeta) or _width_from_clip(run, cfg.fg_size)
    return RunModel(run, model, cfg, centres, {"centres": cmeta, "model": {k: v for k, v in (mmeta or {}).items()
                                                                          if k in ("image_width", "image_size")}},
                    width)


def _student_dir(run: RunModel, fg: float) -> Path:
    if abs(fg - float(run.cfg.fg_size)) < 0.5:
        return run.path / "student"
    return run.path / f"student_{int(round(fg))}px"


def student_for(run: RunModel, manifest, width: int, steps: int = 300, seed: int = 0, progress: bool = True,
                log=None):
    """The dense student for clips of this frame width: loaded from the run folder, else distilled on
    ``manifest``'s frames (test split excluded) and saved there. Returns ``(student, folder, distilled)``."""
    from .distill import DistillConfig, load_student, train_student

    log = log or (lambda s: print(s, file=sys.stderr))
    cfg = run.config_for(width)
    folder = _student_dir(run, float(cfg.fg_size))
    if (folder / "student.safetensors").is_file():
        st = load_student(folder)
        if st.dim == run.model.dim and abs(st.cfg.fg_size - cfg.fg_size) < 0.5:
            return st, folder, False
        log(f"{folder} holds a student for other clips (dim {st.dim}, clip {st.cfg.fg_size:g} px): distilling anew")
    if int(steps) < 1:
        raise fail("the fast path needs a distilled student and --distill-steps is 0; use --exact", folder, None,
                   "--distill-steps")
    log(f"distilling the dense student ({steps} steps, clip {cfg.fg_size:g} px) into {folder}: "
        "once per model and clip size")
    res = train_student(run.model, manifest, DistillConfig(steps=int(steps), seed=int(seed)), folder, teacher_cfg=cfg,
                        centres=run.centres, progress=progress)
    return res.student, folder, True


def build_segmenter(run, m, frames, exact: bool, stride, roi: str, distill_steps: int, seed: int,
                    progress: bool = True):
    """``(segment_fn(image) -> Segmentation, settings dict)`` for a loaded run on manifest ``m``."""
    from .dense import segment_fast
    from .exact import exact_embed_fn
    from ..errors import fail
    from ..io import sha256_file
    from .segment import segment_exact

    width = m.calibration.width
    cfg = run.config_for(width)
    stride = default_stride(width) if stride is None else int(stride)
    if stride < 1:
        raise fail(f"--stride must be >= 1, got {stride}", None, None, "--stride")
    window = int(round(cfg.fg_size))
    if window > m.calibration.height // (2 if roi == "bottom_half" else 1):
        raise fail(f"the model's {window} px clip does not fit the {roi} region of {width}x{m.calibration.height} "
                   "frames", m.path, None, "calibration.image_size")
    if run.train_width is None:
        print(f"note: {run.path} does not record its training image width; its {window} px clip is used as is",
              file=sys.stderr)
    mfile = run.path / "model" / "model.safetensors"
    settings = {"model": sha256_file(mfile) if mfile.is_file() else str(run.path),
                "centres_sha256": sha256_file(run.path / "clusters" / "centres.npz"),
                "path": "exact" if exact else "fast", "stride": stride, "roi": roi, "window": window, "k": run.k}
    centres = run.centres
    if exact:
        fn = exact_embed_fn(run.model, cfg)
        return (lambda img: segment_exact(fn, img, centres, roi=roi, stride=stride, fg_size=window, batch=4096)), settings

    from ..method.frame_net import frame_of, frame_only

    frame = frame_of(run.model)
    if frame_only(run.model):  # the frame network alone is the embedding: its map at every window, no student
        settings["path"] = "frame"
        return (lambda img: segment_fast(None, img, centres, roi=roi, stride=stride, fg_size=window, frame=frame)), \
            settings
    pool = [f for f in m.frames if f.split != "test"]
    src = m if pool else m.model_copy(update={"frames": [f.model_copy(update={"split": None}) for f in m.frames]})
    if not pool:
        src._path = m._path
        print("note: every frame is a test frame; the student learns the teacher's embeddings on them "
              "(no label is used)", file=sys.stderr)
    student, folder, _ = student_for(run, src, width, steps=distill_steps, seed=seed, progress=progress)
    settings["student"] = sha256_file(folder / "student.safetensors")
    return (lambda img: segment_fast(student, img, centres, roi=roi, stride=stride, fg_size=window, frame=frame)), \
        settings
