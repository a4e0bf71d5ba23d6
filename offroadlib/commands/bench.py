"""``python -m offroadlib bench {dense,train,bev}``: measured speed and agreement, ratios from one process.

- ``bench dense``: per frame, the exact batched sliding window (:class:`offroadlib.dense.ExactEmbed`
  through :func:`offroadlib.segment.segment_exact`) and the fast dense path
  (:func:`offroadlib.dense.segment_fast`), their time ratio, their pixel label agreement, and the
  anchor accuracy and Hungarian mIoU of each (centres: K-means on the teacher's training anchors,
  used by both). Without ``--manifest`` a synthetic subset is generated in ``--work``; without
  ``--teacher`` / ``--student`` they are trained there (reused on the next run).
- ``bench train``: a training step split into sampling + crop, augmentation, forward + backward.
- ``bench bev``: :func:`offroadlib.bev_bench.bench_bev`.

Every report states the hardware (CPU model, cores, torch threads, load average at the start):
this machine's 2 cores are shared, so absolute times vary; the ratios are measured in one run.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..errors import OffroadError

__all__ = ["add_arguments", "run", "hardware", "bench_dense", "bench_train", "QUICK"]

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


def _work_manifest(args, work: Path, quick: bool):
    from ..manifest import load_manifest

    if args.manifest:
        return load_manifest(args.manifest)
    path = work / "synth" / "manifest.yaml"
    if not path.is_file():
        from ..synth import generate

        q = QUICK if quick else {"synth_frames": args.synth_frames, "width": 640, "height": 360}
        print(f"generating {q['synth_frames']} synthetic frames ({q['width']}x{q['height']}) in {path.parent}",
              file=sys.stderr)
        generate("A", q["synth_frames"], args.seed, path.parent, width=q["width"], height=q["height"],
                 annotated_fraction=0.25, test_fraction=0.25, lidar=False, progress=False)
    return load_manifest(path)


def _teacher(args, m, work: Path, quick: bool):
    from ..checkpoint import load_model

    if args.teacher:
        return load_model(args.teacher)
    out = work / "teacher"
    if not (out / "model.safetensors").is_file():
        from ..train import train
        from ..variants import variant_config

        over = dict(QUICK["teacher"]) if quick else {"batch_size": 16}
        steps = QUICK["teacher_steps"] if quick else args.teacher_steps
        cfg = variant_config("BG256", steps=steps, steps_per_epoch=steps, seed=args.seed, **over)
        print(f"training a teacher (BG256, {steps} steps) in {out}", file=sys.stderr)
        train(m, cfg, out, progress=False)
    return load_model(out)


def _student(args, m, teacher, tcfg, centres, work: Path, quick: bool):
    from ..distill import DistillConfig, load_student, train_student

    if args.student:
        return load_student(args.student)
    out = work / "student"
    if not (out / "student.safetensors").is_file():
        steps = QUICK["distill_steps"] if quick else args.distill_steps
        kw = {"targets_per_frame": QUICK["targets_per_frame"]} if quick else {}
        print(f"distilling the teacher into a dense student ({steps} steps) in {out}", file=sys.stderr)
        train_student(teacher, m, DistillConfig(steps=steps, seed=args.seed, **kw), out, teacher_cfg=tcfg,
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
    from ..dense import dense_embed_fn, exact_embed_fn, segment_fast
    from ..evaluate import evaluate_anchors
    from ..metrics import hungarian_scores
    from ..segment import label_agreement, segment_exact

    evalf = [f for f in m.frames if f.split == "test"] or [f for f in m.frames if f.split is None] or m.frames
    evalf = evalf[:max(1, int(frames))]
    exact_fn = exact_embed_fn(teacher, tcfg, batch=exact_batch, bf16=bf16)
    rows, segs_e, segs_f, masks = [], [], [], []
    img0 = m.load_image(evalf[0])
    for _ in range(3):  # warm-up: trace, freeze and let oneDNN fuse (the first calls profile the graph)
        segment_fast(student, img0, centres, roi=roi, stride=stride, bf16=bf16)
        exact_fn(img0, np.repeat(np.array([[img0.shape[1] / 2, img0.shape[0] * 0.75]], np.float32), exact_batch, 0))
    for f in evalf:  # one exact and one fast segmentation per frame, same process, back to back
        img = m.load_image(f)
        c0 = time.process_time()
        se = segment_exact(exact_fn, img, centres, roi=roi, stride=stride, batch=max(exact_batch, 4096))
        c1 = time.process_time()
        sf = segment_fast(student, img, centres, roi=roi, stride=stride, bf16=bf16)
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
    n_gt = max([c.id for c in m.classes or []] + [0]) + 1
    for name, fn, segs in (("exact", exact_fn, segs_e), ("fast", dense_embed_fn(student, roi, bf16), segs_f)):
        sc: dict[str, Any] = {"anchor_accuracy": None, "miou": None, "pixel_accuracy": None}
        if m.frames_with_anchors("test"):
            sc["anchor_accuracy"] = float(evaluate_anchors(fn, centres, manifest=m, split="test")["accuracy"])
        if len(masks) == len(segs):
            h = hungarian_scores([x.labels for x in segs], masks, ignore_ids=m.ignore_ids, n_pred=len(centres), n_gt=n_gt)
            sc["miou"], sc["pixel_accuracy"] = float(h["miou"]), float(h["accuracy"])
        out[name] = sc
    out["targets"] = {"ratio>=50": out["ratio"] >= 50, "fast_s<0.25": out["fast_s"] < 0.25,
                      "agreement>=0.90": out["agreement"] >= 0.90}
    return out


def bench_train(m, steps: int = 10, variant: str = "BG256", **overrides) -> dict[str, Any]:
    """:func:`offroadlib.train.profile_step` plus the share of sampling + crop + augmentation (target < 0.25)
    and ``cpu_share``: the process's CPU seconds per wall second and thread (1 = it had the cores alone)."""
    from ..train import profile_step
    from ..variants import variant_config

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


def add_arguments(p: argparse.ArgumentParser) -> None:
    from .bench_drive import add_drive_arguments

    sub = p.add_subparsers(dest="what", metavar="{dense,train,bev,segment,map}", required=True)
    d = sub.add_parser("dense", help="exact vs fast dense segmentation: time ratio, agreement, accuracy")
    d.add_argument("--manifest", help="manifest to bench on (default: synthetic frames in --work)")
    d.add_argument("--teacher", help="trained encoder run folder (default: train one in --work)")
    d.add_argument("--student", help="distilled student folder (default: distil one in --work)")
    d.add_argument("--frames", type=int, default=2, help="evaluation frames timed (default 2)")
    d.add_argument("--stride", type=int, default=3)
    d.add_argument("--k", type=int, default=6, help="K-means clusters (default 6)")
    d.add_argument("--bf16", action="store_true", help="bf16 autocast on both paths")
    d.add_argument("--exact-batch", type=int, default=1024, help="windows per teacher forward (default 1024)")
    d.add_argument("--synth-frames", type=int, default=40, help="synthetic frames generated without --manifest")
    d.add_argument("--teacher-steps", type=int, default=150)
    d.add_argument("--distill-steps", type=int, default=300)
    d.add_argument("--quick", action="store_true", help="tiny frames and models (smoke test, seconds)")
    t = sub.add_parser("train", help="training step split: sampling + crop, augmentation, forward + backward")
    t.add_argument("--manifest", help="manifest with anchors (default: synthetic frames in --work)")
    t.add_argument("--steps", type=int, default=10)
    t.add_argument("--variant", default="BG256")
    t.add_argument("--batch-size", type=int, default=None)
    t.add_argument("--synth-frames", type=int, default=40)
    t.add_argument("--quick", action="store_true")
    b = sub.add_parser("bev", help="BEV vote accumulation (5 M points into 200 x 200)")
    b.add_argument("--points", type=int, default=5_000_000)
    b.add_argument("--size", type=int, default=200)
    b.add_argument("--repeats", type=int, default=3)
    for s in (d, t, b, *add_drive_arguments(sub)):
        s.add_argument("--json", action="store_true", help="print machine-readable JSON only")
        s.add_argument("--out", help="also write the JSON result to this file")
        s.add_argument("--work", default="runs/bench", help="cache folder for generated data and models")
        s.add_argument("--seed", type=int, default=0)
        s.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def _print_dense(r: dict) -> None:
    hw = r["hardware"]
    print(f"bench dense: {r['frames']} frame(s) {r['image_size'][0]}x{r['image_size'][1]}, ROI {r['roi']}, "
          f"stride {r['stride']}, {r['n_windows']} windows/frame, bf16={r['bf16']}")
    print(f"hardware: {hw['cpu']}, {hw['cores']} core(s), {hw['torch_threads']} torch thread(s), "
          f"load {hw['load_average_1min']}, torch {hw['torch']}" + (f", GPU {hw['gpu']}" if hw["gpu"] else ""))
    print(f"{'frame':>10} {'exact s':>9} {'fast s':>8} {'ratio':>7} {'exact cpu':>10} {'fast cpu':>9} "
          f"{'cpu ratio':>9} {'agree':>7}")
    for row in r["per_frame"]:
        print(f"{row['frame']:>10} {row['exact_s']:9.3f} {row['fast_s']:8.4f} {row['ratio']:7.1f} "
              f"{row['exact_cpu_s']:10.3f} {row['fast_cpu_s']:9.4f} {row['cpu_ratio']:9.1f} {row['agreement']:7.4f}")
    print(f"median: exact {r['exact_s']:.3f} s/frame, fast {r['fast_s']:.4f} s/frame, ratio {r['ratio']:.1f}x "
          f"(wall, this run); CPU time ratio {r['cpu_ratio']:.1f}x; pixel agreement {r['agreement']:.4f}")
    print(f"{'path':>6} {'anchor R':>9} {'mIoU':>7} {'pix acc':>8}")
    for name in ("exact", "fast"):
        s = r[name]
        print(f"{name:>6} {_fmt(s['anchor_accuracy']):>9} {_fmt(s['miou']):>7} {_fmt(s['pixel_accuracy']):>8}")
    print("targets: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in r["targets"].items()))
    print("paper: ~30 ms per patch on an NVIDIA TITAN X (exact windows)")


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads:
        torch.set_num_threads(int(args.threads))
    work = Path(args.work)
    quick = bool(getattr(args, "quick", False))
    if args.what in ("segment", "map"):
        from .bench_drive import print_drive, run_drive

        r = run_drive(args)
        r["hardware"], r["bench"] = hardware(), args.what
        if args.out:
            from ..io import write_json

            write_json(args.out, r)
        print_drive(r, args.json)
        return 0
    if args.what == "bev":
        from ..bev_bench import bench_bev

        try:
            r = bench_bev(n_points=args.points, size=args.size, repeats=args.repeats, seed=args.seed)
        except ValueError as exc:
            raise OffroadError(str(exc)) from None
    elif args.what == "train":
        m = _work_manifest(args, work, quick)
        over = dict(QUICK["teacher"]) if quick else {}
        if args.batch_size:
            over["batch_size"] = args.batch_size
        r = bench_train(m, steps=max(1, args.steps), variant=args.variant, seed=args.seed, **over)
    else:
        from ..dense import exact_embed_fn
        from ..evaluate import train_centres

        if args.frames < 1 or args.stride < 1 or args.k < 1:
            raise OffroadError("--frames, --stride and --k must be >= 1")
        m = _work_manifest(args, work, quick)
        teacher, tcfg = _teacher(args, m, work, quick)
        centres, _ = train_centres(exact_embed_fn(teacher, tcfg), m, k=args.k, seed=args.seed)
        student = _student(args, m, teacher, tcfg, centres, work, quick)
        if student.dim != teacher.dim:
            raise OffroadError(f"student dim {student.dim} != teacher dim {teacher.dim}: not this teacher's student")
        r = bench_dense(m, teacher, tcfg, student, centres, frames=args.frames, stride=args.stride,
                        bf16=args.bf16, exact_batch=args.exact_batch)
    r["hardware"] = hardware()
    r["bench"] = args.what
    r["paper"] = {"ms_per_patch": 30.0, "hardware": "NVIDIA TITAN X (Gao et al. 2021)"}
    if args.out:
        from ..io import write_json

        write_json(args.out, r)
    if args.json:
        print(json.dumps(r, indent=1, default=float))
    elif args.what == "dense":
        _print_dense(r)
    else:
        hw = r["hardware"]
        print(f"bench {args.what} on {hw['cpu']}, {hw['cores']} core(s), {hw['torch_threads']} torch thread(s), "
              f"load {hw['load_average_1min']}")
        for k, v in r.items():
            if k not in ("hardware", "paper", "all_seconds", "bench"):
                print(f"  {k:24s} {_fmt(v)}")
    return 0
