"""Distilling the exact early-fusion teacher into the dense student (issue 7), and student files.

Targets: the teacher's embeddings (:class:`offroadlib.inference.exact.ExactEmbed`, the exact composed
windows) at ``targets_per_frame`` random window centres in the ROI of every frame of the
manifests, test frames excluded by default (no label of any kind is used, so the unlabelled frames
of a drive are legitimate training data; excluding the test frames keeps the agreement measured
on them a measurement on unseen images). One step: ``batch`` frames' ROI inputs (ROI + margin,
exactly :func:`offroadlib.inference.dense.region_input`, the inference input) go through the student; the
map is read at the targets (:func:`~offroadlib.inference.dense_encoder.sample_map`) and the loss is

``L = mean(1 - cos(z_s, z_t)) + ce_weight * CE(z_s . C^T / ce_tau, argmax_k z_t . C_k)``

where the second term (given K-means centres ``C`` of the teacher) optimises argmax agreement
directly. Adam with a cosine learning-rate decay; seeded.

Files: ``student.safetensors`` (weights only, loaded without unpickling) + ``student.json``
(DenseConfig, DistillConfig, teacher provenance, loss history).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file

from .dense import region_input
from .exact import exact_embed_fn
from .dense_encoder import DenseConfig, DenseStudent, sample_map
from ..device import resolve_device
from ..checks import check_config_keys
from ..errors import OffroadError, fail
from ..io import atomic_path, read_json, write_json
from ..data.manifest import Manifest
from ..method.frame_net import frame_embed, scale_parts
from ..method.patches import to_image_tensor
from .segment import resolve_roi
from ..schedule import adam, cosine_decay

__all__ = ["DistillConfig", "DistillResult", "train_student", "save_student", "load_student", "target_centers"]

FORMAT = "offroadlib-dense-student-1"


@dataclass
class DistillConfig:
    """Distillation settings. ``widths``/``out_stride``/``margin``: the student (:class:`DenseConfig`);
    ``max_frames``: frames used (evenly spaced); ``exclude_split``: frames of this split are never used
    (nor validation frames, nor frames of drives without training frames)."""

    steps: int = 300
    batch: int = 2
    targets_per_frame: int = 1024
    max_frames: int = 32
    lr: float = 3e-3
    weight_decay: float = 1e-4
    ce_weight: float = 1.0
    ce_tau: float = 0.05
    widths: tuple[int, int, int, int] = (16, 32, 64, 96)
    out_stride: int = 8
    margin: Optional[int] = None  # default: the teacher's background half-size, rounded up
    roi: Any = "bottom_half"
    exclude_split: Optional[str] = "test"
    teacher_batch: int = 1024
    seed: int = 0
    device: str = "auto"
    num_threads: Optional[int] = None

    def __post_init__(self) -> None:
        for k in ("steps", "batch", "targets_per_frame", "max_frames", "teacher_batch"):
            if int(getattr(self, k)) < 1:
                raise OffroadError(f"distill config {k} must be >= 1, got {getattr(self, k)}")
        if not self.lr > 0 or self.weight_decay < 0 or self.ce_weight < 0 or not self.ce_tau > 0:
            raise OffroadError("distill config needs lr > 0, weight_decay >= 0, ce_weight >= 0, ce_tau > 0")
        self.widths = tuple(int(w) for w in self.widths)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["widths"] = list(self.widths)
        d["roi"] = self.roi if isinstance(self.roi, str) else list(self.roi)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DistillConfig":
        check_config_keys(cls, d, "distill")
        return cls(**d)


@dataclass
class DistillResult:
    student: DenseStudent
    history: list[dict[str, float]]
    paths: dict[str, Path]
    log: dict[str, Any] = field(default_factory=dict)


def target_centers(height: int, width: int, n: int, window: float, roi: Any, rng: np.random.Generator
                   ) -> np.ndarray:
    """``(n, 2)`` float32 uniform window centres whose ``window``-px window lies inside the ROI.

    Examples:
        >>> c = target_centers(360, 640, 1000, 32, "bottom_half", np.random.default_rng(0))
        >>> c.shape, bool(c[:, 1].min() >= 180 + 15.5), bool(c[:, 0].max() <= 639 - 15.5)
        ((1000, 2), True, True)
    """
    x0, y0, x1, y1 = resolve_roi(height, width, roi)
    lo = np.array([x0, y0]) - 0.5 + window / 2
    hi = np.array([x1, y1]) - 0.5 - window / 2
    hi = np.maximum(hi, lo)
    return (lo + rng.random((n, 2)) * (hi - lo)).astype(np.float32)


def _frames(ms: Sequence[Manifest], cfg: DistillConfig) -> list[tuple[Manifest, Any]]:
    # never a validation frame, nor a frame of a drive that has no training frame (another place)
    seqs = [{f.sequence for f in m.frames if f.split == "train"} for m in ms]
    pool = [(m, f) for m, s in zip(ms, seqs) for f in m.frames
            if (cfg.exclude_split is None or f.split != cfg.exclude_split) and f.split != "val"
            and (not s or f.sequence in s)]
    if not pool:
        raise OffroadError(f"no frames to distil on (all are in split '{cfg.exclude_split}')")
    pick = np.unique(np.linspace(0, len(pool) - 1, min(cfg.max_frames, len(pool))).round().astype(int))
    return [pool[i] for i in pick]


def _resolve_teacher(teacher, teacher_cfg, device):
    if isinstance(teacher, (str, Path)):
        from ..method.checkpoint import load_model

        return load_model(teacher, device)
    if teacher_cfg is None:
        raise OffroadError("train_student with a teacher model needs teacher_cfg= (its TrainConfig)")
    return teacher.to(device).eval(), teacher_cfg


def train_student(teacher, manifests: Manifest | Sequence[Manifest], cfg: Optional[DistillConfig] = None,
                  out_dir: str | Path | None = None, teacher_cfg=None, centres: Optional[np.ndarray] = None,
                  progress: bool = True, init: Optional[DenseStudent] = None) -> DistillResult:
    """Distil ``teacher`` into a :class:`DenseStudent`.

    Args:
        teacher: a run folder / ``model.safetensors`` path, or an encoder (then give ``teacher_cfg``).
        manifests: frames to distil on (images only; see :class:`DistillConfig` for which).
        cfg: :class:`DistillConfig` (default one when None).
        out_dir: where ``student.safetensors`` / ``student.json`` go (None: not saved).
        centres: ``(K, D)`` teacher K-means centres for the cross-entropy term (None: cosine only). For a teacher with
            a frame network (:mod:`offroadlib.method.frame_net`) the student learns its window embeddings (``D`` =
            ``teacher.dim``) and the centres are the pair's: the labels of the cross-entropy term pair the
            student's (or the teacher's) window embedding with the teacher's fixed frame features.
        init: continue from this student's weights (its architecture replaces ``cfg``'s widths/stride).
    Returns:
        :class:`DistillResult` (student in eval mode, per-step history, paths, log).
    """
    from tqdm import tqdm

    cfg = cfg or DistillConfig()
    if cfg.num_threads:
        torch.set_num_threads(int(cfg.num_threads))
    device = resolve_device(cfg.device)
    t_model, tcfg = _resolve_teacher(teacher, teacher_cfg, device)
    bg = tcfg.fg_size * (tcfg.bg_scale or 1.0) * max(tcfg.view_scales)  # the largest view
    margin = int(math.ceil(bg / 2)) if cfg.margin is None else int(cfg.margin)
    dcfg = DenseConfig(dim=t_model.dim, widths=cfg.widths, out_stride=cfg.out_stride, margin=margin,
                       fg_size=float(tcfg.fg_size))
    ms = [manifests] if isinstance(manifests, Manifest) else list(manifests)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    t0 = time.perf_counter()
    teach = exact_embed_fn(t_model, tcfg, batch=cfg.teacher_batch, pair=False)  # the student learns the windows
    frame = frame_embed(t_model) if centres is not None else None
    xs, uvs, zts, zfs, sizes = [], [], [], [], set()
    frames = _frames(ms, cfg)
    for m, f in tqdm(frames, desc="teacher targets", disable=not progress, file=sys.stderr, leave=False):
        img = m.load_image(f)  # one teacher pass per frame over its target windows
        h, w = img.shape[:2]
        c = target_centers(h, w, cfg.targets_per_frame, tcfg.fg_size, cfg.roi, rng)
        x, (ox, oy) = region_input(to_image_tensor(img, device), resolve_roi(h, w, cfg.roi), margin)
        xs.append(x[0])
        sizes.add(tuple(x.shape[2:]))
        uvs.append(torch.from_numpy(c - np.array([ox, oy], np.float32)))
        zts.append(torch.from_numpy(teach(img, c)))
        if frame is not None:  # the teacher's frame features there: the labels are the pair's
            zfs.append(torch.from_numpy(frame(img, c)))
    if len(sizes) != 1:
        raise fail(f"distillation needs frames of one size, got ROI inputs {sorted(sizes)}")
    teacher_s = time.perf_counter() - t0
    X, UV, ZT = torch.stack(xs), torch.stack(uvs).to(device), torch.stack(zts).to(device)  # (F,3,Hp,Wp) (F,N,2) (F,N,D)
    C = None if centres is None else F.normalize(torch.as_tensor(np.asarray(centres, np.float32), device=device), dim=1)
    ZF = torch.stack(zfs).to(device) if zfs else None  # (F, N, D2): fixed; the student's windows pair with it

    def paired(z: torch.Tensor, idx=None) -> torch.Tensor:  # as frame_net.pair (its weight: frame.net.cfg.weight)
        if ZF is None:
            return z
        return torch.cat(scale_parts(z, ZF if idx is None else ZF[idx], frame.net.cfg.weight), -1)

    tgt_lab = None if C is None else (paired(ZT) @ C.T).argmax(-1)  # (F, N) teacher labels
    if init is not None:
        if init.dim != dcfg.dim or init.cfg.margin != margin:
            raise OffroadError(f"init student has dim {init.dim}, margin {init.cfg.margin}; the teacher needs "
                               f"{dcfg.dim}, {margin}")
        dcfg = init.cfg
    student = DenseStudent(dcfg).to(device).to(memory_format=torch.channels_last)
    if init is not None:
        student.load_state_dict(init.state_dict())
    opt = adam(student.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: cosine_decay(1.0, s, cfg.steps))
    gen = torch.Generator().manual_seed(cfg.seed)
    history: list[dict[str, float]] = []
    student.train()
    t1 = time.perf_counter()
    bar = tqdm(range(cfg.steps), desc="distil", disable=not progress, file=sys.stderr, leave=False)
    for step in bar:
        idx = torch.randint(0, X.shape[0], (min(cfg.batch, X.shape[0]),), generator=gen).to(device)
        x = X[idx].contiguous(memory_format=torch.channels_last)
        zs = sample_map(student(x), UV[idx], tuple(x.shape[2:]))      # (b, N, D) unit
        cos = (zs * ZT[idx]).sum(-1)                                  # (b, N)
        loss_cos = (1 - cos).mean()
        loss = loss_cos
        agree = float("nan")
        if C is not None:
            logits = paired(zs, idx) @ C.T / cfg.ce_tau               # (b, N, K)
            loss_ce = F.cross_entropy(logits.reshape(-1, C.shape[0]), tgt_lab[idx].reshape(-1))
            loss = loss + cfg.ce_weight * loss_ce
            agree = float((logits.argmax(-1) == tgt_lab[idx]).float().mean())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        history.append({"step": step + 1, "loss": float(loss.detach()), "cos": float(cos.mean().detach()),
                        "agreement": agree})
        bar.set_postfix(loss=f"{history[-1]['loss']:.4f}", cos=f"{history[-1]['cos']:.3f}")
    student.eval()
    log = {"teacher_targets_s": teacher_s, "train_s": time.perf_counter() - t1, "n_frames": len(frames),
           "frames": [f.id for _, f in frames], "targets": int(UV.shape[0] * UV.shape[1]),
           "final": history[-1] if history else None, "device": str(device), "continued": init is not None}
    paths: dict[str, Path] = {}
    if out_dir is not None:
        paths = save_student(out_dir, student, cfg, {"teacher_config": tcfg.to_dict(), "history": history, "log": log})
    return DistillResult(student, history, paths, log)


def save_student(out_dir: str | Path, student: DenseStudent, cfg: Optional[DistillConfig] = None,
                 extra: Optional[dict[str, Any]] = None) -> dict[str, Path]:
    """Write ``student.safetensors`` and ``student.json`` atomically into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st, js = out / "student.safetensors", out / "student.json"
    with atomic_path(st) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in student.state_dict().items()}, str(tmp),
                  metadata={"format": FORMAT})
    write_json(js, {"format": FORMAT, "dense_config": student.cfg.to_dict(),
                    "distill_config": cfg.to_dict() if cfg else None, **(extra or {})})
    return {"student": st, "student_json": js}


def load_student(path: str | Path, device: str | torch.device = "cpu") -> DenseStudent:
    """Load a student from a folder or its ``student.safetensors`` (never unpickles).

    Raises:
        OffroadError: missing / malformed files or weights that do not fit the config.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "student.safetensors"
    meta = read_json(path.with_suffix(".json"))
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise fail(f"not an offroadlib dense student (expected format '{FORMAT}')", path.with_suffix(".json"))
    if not path.is_file():
        raise fail("student weights not found", path)
    try:
        state = load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types on corrupt files
        raise fail(f"cannot read safetensors ({type(exc).__name__}: {exc})", path) from None
    student = DenseStudent(DenseConfig.from_dict(meta["dense_config"]))
    try:
        student.load_state_dict(state)
    except RuntimeError as exc:
        raise fail(f"weights do not match the student config ({str(exc).splitlines()[0]})", path) from None
    return student.to(device).eval()
