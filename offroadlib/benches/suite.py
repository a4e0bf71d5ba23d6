"""Benchmarks as library functions (the ``bench`` command prints them): dense segmentation exact vs
fast, the training step's split; :mod:`offroadlib.benches.bev` beside it times BEV accumulation.

- :func:`bench_dense`: per frame, the exact batched sliding window (:class:`offroadlib.inference.exact.ExactEmbed`
  through :func:`offroadlib.inference.segment.segment_exact`) and the fast dense path
  (:func:`offroadlib.inference.dense.segment_fast`), their time ratio, their pixel label agreement, and the
  anchor accuracy and Hungarian mIoU of each (centres: K-means on the teacher's training anchors,
  used by both). :func:`work_manifest`, :func:`teacher_model` and :func:`student_model` make (once,
  in a work folder) what it needs when none is given.
- :func:`bench_train`: a training step split into sampling + crop, augmentation, forward + backward.

Every report states the hardware (:func:`hardware`: CPU model, cores, torch threads, load average
at the start): this machine's 2 cores are shared, so absolute times vary; the ratios are measured
in one run.
"""
from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

__all__ = ["QUICK", "hardware", "work_manifest", "teacher_model", "student_model", "bench_dense", "bench_train"]

# tiny sizes for tests and smoke runs (seconds, not minutes)
QUICK = {"synth_frames": 8, "width": 160, "height": 96, "teacher_steps": 6, "distill_steps": 30,
         "teacher": {"fg_size": 8.0, "input_size": 32, "width": 0.25, "dim": 16, "batch_size": 8, "n_neg": 4},
         "targets_per_frame": 256}


def hardware() -> dict[str, Any]:
    """CPU model (``/proc/cpuinfo``), cores, torch threads, load average, torch version, GPU if any."""
    import torch

    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cores": cores, "torch_threads": torch.get_num_threads(),
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
            "torch": torch.__version__,
            "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None}


def work_manifest(manifest: Optional[str], work: Path, quick: bool = False, synth_frames: int = 40, seed: int = 0):
    """``manifest`` loaded, or synthetic subset A generated once in ``work/synth`` (QUICK sizes when ``quick``)."""
    from ..data.manifest import load_manifest

    if manifest:
        return load_manifest(manifest)
    path = Path(work) / "synth" / "manifest.yaml"
    if not path.is_file():
        from ..data.synth import generate

        q = QUICK if quick else {"synth_frames": synth_frames, "width": 640, "height": 360}
        print(f"generating {q['synth_frames']} synthetic frames ({q['width']}x{q['height']}) in {path.parent}",
              file=sys.stderr)
        generate("A", q["synth_frames"], seed, path.parent, width=q["width"], height=q["height"],
                 annotated_fraction=0.25, test_fraction=0.25, lidar=False, progress=False)
    return load_manifest(path)


def teacher_model(m, work: Path, teacher: Optional[str] = None, quick: bool = False, steps: int = 150, seed: int = 0):
    """``(model, config)``: the run folder ``teacher``, or a BG256 encoder trained once in ``work/teacher``."""
    from ..method.checkpoint import load_model

    if teacher:
        return load_model(teacher)
    out = Path(work) / "teacher"
    if not (out / "model.safetensors").is_file():
        from ..method.train import train
        from ..method.variants import variant_config

        over = dict(QUICK["teacher"]) if quick else {"batch_size": 16}
        steps = QUICK["teacher_steps"] if quick else steps
        cfg = variant_config("BG256", steps=steps, steps_per_epoch=steps, seed=seed, **over)
        print(f"training a teacher (BG256, {steps} steps) in {out}", file=sys.stderr)
        train(m, cfg, out, progress=False)
    return load_model(out)


def student_model(m, teacher, tcfg, centres, work: Path, student: Optional[str] = None, quick: bool = False,
                  steps: int = 300, seed: int = 0):
    """The dense student folder ``student``, or ``teacher`` distilled once into ``work/student``."""
    from ..inference.distill import DistillConfig, load_student, train_student

    if student:
        return load_student(student)
    out = Path(work) / "student"
    if not (out / "student.safetensors").is_file():
        steps = QUICK["distill_steps"] if quick else steps
        kw = {"targets_per_frame": QUICK["targets_per_frame"]} if quick else {}
        print(f"distilling the teacher into a dense student ({steps} steps) in {out}", file=sys.stderr)
        train_student(teacher, m, DistillConfig(steps=steps, seed=seed, **kw), out, teacher_cfg=tcfg,
                      centres=centres, progress=False)
    return load_student(out)


def bench_dense(m, teacher, tcfg, student, centres: np.ndarray, frames: int = 2, stride: int = 3,
                roi="bottom_half", bf16: bool = False, exact_batch: int = 1024) -> dict[str, Any]:
    """Time and compare the exact and fast paths on ``frames`` evaluation frames of ``m``.

    Returns:
        dict with ``per_frame`` rows (``exact_s``, ``fast_s``, ``ratio``, ``agreement``, ``n_windows``) and
        the summary ``exact_s``, ``fast_s`` (medians), ``ratio`` (median of per-frame ratios),
        ``agreement`` (pooled), the same in process CPU seconds (``exact_cpu_s``, ``fast_cpu_s``,
        ``cpu_ratio``: robust to other users of a shared machine), ``exact`` / ``fast`` scores (``anchor_accuracy``, ``miou``,
        ``pixel_accuracy``), ``targets`` and their pass/fail.
    """
    from ..inference.dense import dense_embed_fn, segment_fast
    from ..inference.exact import exact_embed_fn
    from ..evaluation.evaluate import eval_frames, evaluate_anchors, pixel_scores
    from ..inference.segment import label_agreement, segment_exact

    evalf = eval_frames(m) or m.frames  # timing only: any frame will do when none is held out
    evalf = evalf[:max(1, int(frames))]
    exact_fn = exact_embed_fn(teacher, tcfg, batch=exact_batch, bf16=bf16)
    from ..method.frame_net import frame_of

    frame = frame_of(teacher)  # a pair teacher's frame network joins the student's windows
    rows, segs_e, segs_f, masks = [], [], [], []
    img0 = m.load_image(evalf[0])
    for _ in range(3):  # warm-up: trace, freeze and let oneDNN fuse (the first calls profile the graph)
        segment_fast(student, img0, centres, roi=roi, stride=stride, bf16=bf16, frame=frame)
        exact_fn(img0, np.repeat(np.array([[img0.shape[1] / 2, img0.shape[0] * 0.75]], np.float32), exact_batch, 0))
    for f in evalf:  # one exact and one fast segmentation per frame, same process, back to back
        img = m.load_image(f)
        c0 = time.process_time()
        se = segment_exact(exact_fn, img, centres, roi=roi, stride=stride, batch=max(exact_batch, 4096))
        c1 = time.process_time()
        sf = segment_fast(student, img, centres, roi=roi, stride=stride, bf16=bf16, frame=frame)
        c2 = time.process_time()
        both = se.valid & sf.valid
        rows.append({"frame": f.id, "exact_s": se.seconds, "fast_s": sf.seconds, "ratio": se.seconds / sf.seconds,
                     "exact_cpu_s": c1 - c0, "fast_cpu_s": c2 - c1, "cpu_ratio": (c1 - c0) / max(c2 - c1, 1e-9),
                     "agreement": label_agreement([se], [sf]),
                     "n_windows": se.n_windows, "n_pixels": int(both.sum())})
        segs_e.append(se)
        segs_f.append(sf)
        if f.mask:
            masks.append(m.load_mask(f))
    out: dict[str, Any] = {
        "per_frame": rows, "frames": len(rows), "stride": stride, "roi": roi, "bf16": bf16,
        "image_size": list(img0.shape[1::-1]), "n_windows": rows[0]["n_windows"],
        "exact_s": float(np.median([r["exact_s"] for r in rows])),
        "fast_s": float(np.median([r["fast_s"] for r in rows])),
        "ratio": float(np.median([r["ratio"] for r in rows])),
        "exact_cpu_s": float(np.median([r["exact_cpu_s"] for r in rows])),
        "fast_cpu_s": float(np.median([r["fast_cpu_s"] for r in rows])),
        "cpu_ratio": float(np.median([r["cpu_ratio"] for r in rows])),
        "agreement": label_agreement(segs_e, segs_f),
    }
    for name, fn, segs in (("exact", exact_fn, segs_e), ("fast", dense_embed_fn(student, roi, bf16, frame=frame), segs_f)):
        sc: dict[str, Any] = {"anchor_accuracy": None, "miou": None, "pixel_accuracy": None}
        if m.frames_with_anchors("test"):
            sc["anchor_accuracy"] = float(evaluate_anchors(fn, centres, manifest=m, split="test")["accuracy"])
        if len(masks) == len(segs):
            h = pixel_scores(segs, masks, m.ignore_ids, n_pred=len(centres))
            sc["miou"], sc["pixel_accuracy"] = h["miou"], h["pixel_accuracy"]
        out[name] = sc
    out["targets"] = {"ratio>=50": out["ratio"] >= 50, "fast_s<0.25": out["fast_s"] < 0.25,
                      "agreement>=0.90": out["agreement"] >= 0.90}
    return out


def bench_train(m, steps: int = 10, variant: str = "BG256", **overrides) -> dict[str, Any]:
    """:func:`offroadlib.method.train.profile_step` plus the share of sampling + crop + augmentation (target < 0.25)
    and ``cpu_share``: the process's CPU seconds per wall second and thread (1 = it had the cores alone)."""
    from ..method.train import profile_step
    from ..method.variants import variant_config

    cfg = variant_config(variant, **overrides)
    w0, c0 = time.perf_counter(), time.process_time()
    r = profile_step(m, cfg, steps=steps)
    r["wall_s_total"], r["cpu_s_total"] = time.perf_counter() - w0, time.process_time() - c0
    # CPU seconds used per wall second, divided by the threads: < 1 when other processes share the cores
    r["cpu_share"] = r["cpu_s_total"] / max(r["wall_s_total"], 1e-9) / max(1, __import__("torch").get_num_threads())
    r["data_share"] = (r["sample_s"] + r["augment_s"]) / r["step_s"]
    r["targets"] = {"data_share<0.25": r["data_share"] < 0.25}
    r.update(variant=variant, batch_size=cfg.batch_size, n_neg=cfg.n_neg, input_size=cfg.input_size,
             patches_per_step=cfg.batch_size * (2 + cfg.n_neg), steps=steps)
    return r
