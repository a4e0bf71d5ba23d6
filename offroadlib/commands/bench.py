"""``python -m offroadlib bench {dense,train,bev}``: measured speed and agreement, ratios from one process.

The benches are library functions (:mod:`offroadlib.benches.suite`: ``bench dense`` = :func:`~offroadlib.benches.suite.bench_dense`,
``bench train`` = :func:`~offroadlib.benches.suite.bench_train`; ``bench bev`` = :func:`offroadlib.benches.bev.bench_bev`);
this command parses the arguments and prints the result. Without ``--manifest`` a synthetic subset
is generated in ``--work``; without ``--teacher`` / ``--student`` they are trained there (reused on
the next run). Every report states the hardware.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..errors import OffroadError

__all__ = ["add_arguments", "run"]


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
    t.add_argument("--precision", action="store_true",
                   help="train the --profile recipe in fp32 and in bf16 on --manifest: rates and validation scores of both")
    t.add_argument("--profile", default="real", help="recipe profile for --precision (default real)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="recipe override for --precision (e.g. steps=100, pretrain_steps=0)")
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


def _hardware_line(hw: dict) -> str:
    return (f"hardware: {hw['cpu']}, {hw['cores']} core(s), {hw['torch_threads']} torch thread(s), "
            f"load {hw['load_average_1min']}, torch {hw['torch']}" + (f", GPU {hw['gpu']}" if hw["gpu"] else ""))


def _print_dense(r: dict) -> None:
    print(f"bench dense: {r['frames']} frame(s) {r['image_size'][0]}x{r['image_size'][1]}, ROI {r['roi']}, "
          f"stride {r['stride']}, {r['n_windows']} windows/frame, bf16={r['bf16']}")
    print(_hardware_line(r["hardware"]))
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


def _precision(args: argparse.Namespace, work: Path) -> dict:
    from ..benches.precision import bench_precision
    from ..data.manifest import load_manifest
    from ..method.recipe import recipe_from_profile
    from ..overrides import parse_set

    if not args.manifest:
        raise OffroadError("bench train --precision needs --manifest (frames with training and val/test anchors)")
    over = dict(parse_set(s) for s in args.set)
    over.setdefault("seed", args.seed)
    if args.threads:
        over.setdefault("num_threads", int(args.threads))
    work.mkdir(parents=True, exist_ok=True)
    return bench_precision(load_manifest(args.manifest), recipe_from_profile(args.profile, over), work)


def _print_precision(r: dict) -> None:
    print(f"bench train --precision: recipe {r['recipe']['arch']} {r['recipe']['input_size']} px, "
          f"{r['recipe']['pretrain_steps']} pretraining + {r['recipe']['steps']} anchor steps, seed {r['recipe']['seed']}")
    print(_hardware_line(r["hardware"]))
    print(f"{'':6} {'train samples/s':>16} {'pretrain samples/s':>19} {'frame crops/s':>14} {'seconds':>8} "
          f"{r['split'] + ' R':>7} {'ARI':>6} {'NMI':>6}")
    for name in ("fp32", "bf16"):
        s = r[name]
        print(f"{name:6} {_fmt(s['train_samples_per_s']):>16} {_fmt(s['pretrain_samples_per_s']):>19} "
              f"{_fmt(s.get('frame_crops_per_s')):>14} {s['seconds']:8.1f} {s['accuracy']:7.4f} {s['ari']:6.4f} "
              f"{s['nmi']:6.4f}")
    st, sp, sf = r["speedup_train"], r["speedup_pretrain"], r.get("speedup_frame")
    rates = [f"{n} x{v:.2f}" for n, v in (("training rate", st), ("pretraining", sp), ("frame network", sf)) if v]
    print(f"bf16 / fp32: {', '.join(rates) or 'no rate'}" + ("" if st else " (the windows are not trained)")
          + f"; ARI difference {r['ari_difference']:+.4f} (one seed: compare with the seed spread before choosing)")


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads:
        torch.set_num_threads(int(args.threads))
    work = Path(args.work)
    quick = bool(getattr(args, "quick", False))
    from ..benches.suite import (QUICK, bench_dense, bench_train, hardware, student_model, teacher_model,
                         work_manifest)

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
        from ..benches.bev import bench_bev

        try:
            r = bench_bev(n_points=args.points, size=args.size, repeats=args.repeats, seed=args.seed)
        except ValueError as exc:
            raise OffroadError(str(exc)) from None
    elif args.what == "train" and args.precision:
        r = _precision(args, work)
    elif args.what == "train":
        m = work_manifest(args.manifest, work, quick, args.synth_frames, args.seed)
        over = dict(QUICK["teacher"]) if quick else {}
        if args.batch_size:
            over["batch_size"] = args.batch_size
        r = bench_train(m, steps=max(1, args.steps), variant=args.variant, seed=args.seed, **over)
    else:
        from ..inference.exact import exact_embed_fn
        from ..evaluation.evaluate import train_centres

        if args.frames < 1 or args.stride < 1 or args.k < 1:
            raise OffroadError("--frames, --stride and --k must be >= 1")
        m = work_manifest(args.manifest, work, quick, args.synth_frames, args.seed)
        teacher, tcfg = teacher_model(m, work, args.teacher, quick, args.teacher_steps, args.seed)
        centres, _ = train_centres(exact_embed_fn(teacher, tcfg), m, k=args.k, seed=args.seed)
        student = student_model(m, teacher, tcfg, centres, work, args.student, quick, args.distill_steps, args.seed)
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
    elif args.what == "train" and args.precision:
        _print_precision(r)
    else:
        hw = r["hardware"]
        print(f"bench {args.what} on {hw['cpu']}, {hw['cores']} core(s), {hw['torch_threads']} torch thread(s), "
              f"load {hw['load_average_1min']}")
        for k, v in r.items():
            if k not in ("hardware", "paper", "all_seconds", "bench"):
                print(f"  {k:24s} {_fmt(v)}")
    return 0
