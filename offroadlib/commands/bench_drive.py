"""``python -m offroadlib bench segment|map``: the own-drive commands over a long drive
(:mod:`offroadlib.benches.drive`). Without ``--model`` / ``--manifest`` a synthetic 640x360 subset is
generated and a BG256 encoder trained in ``--work`` (reused on the next run); the student is
distilled on first use and kept in that run folder, as ``segment`` does."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_drive_arguments", "run_drive"]


def add_drive_arguments(sub) -> list:
    """Add the ``segment`` and ``map`` sub-commands to ``bench``'s sub-parsers; returns them."""
    out = []
    for name, help_ in (("segment", "segment command: fast frames/s, exact frames/s, memory over a long drive"),
                        ("map", "map command: frames/s and memory over a long drive")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--model", metavar="RUN", help="run folder (default: train one in --work)")
        s.add_argument("--manifest", help="drive to cycle (default: synthetic 640x360 frames in --work)")
        s.add_argument("--frames", type=int, default=5000, help="frames of the long drive (default 5000, cycled)")
        s.add_argument("--warm", type=int, default=100, help="frames after which memory is the reference (default 100)")
        s.add_argument("--distill-steps", type=int, default=300)
        s.add_argument("--synth-frames", type=int, default=20)
        s.add_argument("--teacher-steps", type=int, default=150)
        s.add_argument("--quick", action="store_true", help="tiny frames and models (smoke test, seconds)")
        if name == "segment":
            s.add_argument("--exact-frames", type=int, default=3, help="frames timed on the exact path (default 3)")
            s.add_argument("--stride", type=int, default=None)
            s.add_argument("--workers", type=int, default=None, help="fast-path workers (default: segment's)")
        else:
            s.add_argument("--mode", choices=("flat", "lidar"), default="flat")
            s.add_argument("--cell", type=float, default=0.2)
        out.append(s)
    return out


def _run_folder(args, work: Path, quick: bool):
    from ..errors import fail
    from ..data.manifest import load_manifest
    from ..inference.run_model import load_run

    if args.manifest:
        m = load_manifest(args.manifest)
    else:
        path = work / ("synth_quick" if quick else "synth640") / "manifest.yaml"
        if not path.is_file():
            from ..data.synth import generate

            w, h, n = (160, 96, 6) if quick else (640, 360, args.synth_frames)
            print(f"generating {n} synthetic frames ({w}x{h}) in {path.parent}", file=sys.stderr)
            generate("A", n, args.seed, path.parent, width=w, height=h, annotated_fraction=0.5, test_fraction=0.2,
                     lidar=args.what == "map", beams=16 if quick else 32, azimuths=256 if quick else 1024,
                     progress=False)
        m = load_manifest(path)
    if args.model:
        return load_run(args.model), m
    run = work / ("run_quick" if quick else "run640")
    if not (run / "clusters" / "centres.npz").is_file():
        from ..method.checkpoint import load_model
        from ..method.cluster import save_centres
        from ..inference.exact import exact_embed_fn
        from ..evaluation.evaluate import train_centres
        from ..method.train import train
        from ..method.variants import variant_config

        if not m.frames_with_anchors("train"):
            raise fail("training the bench model needs anchors on train frames", m.path, None, "--manifest")
        over = dict(fg_size=8.0, input_size=32, width=0.25, dim=16, batch_size=4, n_neg=2) if quick else {"batch_size": 16}
        steps = 4 if quick else args.teacher_steps
        cfg = variant_config("BG256", steps=steps, steps_per_epoch=steps, seed=args.seed, **over)
        print(f"training a BG256 encoder ({steps} steps) in {run}", file=sys.stderr)
        train(m, cfg, run / "model", progress=False)
        model, cfg = load_model(run / "model")
        centres, _ = train_centres(exact_embed_fn(model, cfg), m, k=6 if not quick else 4, seed=args.seed)
        save_centres(run / "clusters" / "centres.npz", centres, {"image_width": m.calibration.width})
    return load_run(run), m


def _print(r: dict) -> None:
    hw = r["hardware"]
    print(f"bench {r['bench']} on {hw['cpu']}, {hw['cores']} core(s), {hw['torch_threads']} torch thread(s), "
          f"load {hw['load_average_1min']}, torch {hw['torch']}")
    if r["bench"] == "segment":
        w, h = r["image_size"]
        print(f"frames {w}x{h}, ROI {r['roi']}, stride {r['stride']} px, clip {r['window']} px, K = {r['k']}; "
              "each frame read, segmented and written (label PNG, scores npz, overlay JPEG)")
        pr = r.get("process") or {}
        if pr:
            ep = r.get("exact_process") or {}
            print(f"process: fast path {pr['workers']} worker(s) x {pr['torch_threads']} torch thread(s), exact path "
                  f"{ep.get('workers', 1)} x {ep.get('torch_threads', '?')}; allocator {pr['allocator']}")
        w = pr.get("workers", 1)
        print(f"fast path:  {r['frames']} frames in {r['fast_s']:.1f} s = {r['fast_fps']:.1f} frames/s "
              f"(model alone {r['fast_model_fps']:.1f} frames/s" + (f" over {w} workers)" if w > 1 else ")"))
        print(f"exact path: {r['exact_frames']} frames, {r['exact_s_per_frame']:.2f} s/frame = {r['exact_fps']:.3f} frames/s "
              f"(same run); fast / exact = {r['ratio']:.0f}x")
    else:
        print(f"map ({r['mode']}, {r['cell']} m cells, grid {r['grid_shape']}): {r['frames']} frames in "
              f"{r['seconds']:.1f} s = {r['map_fps']:.1f} frames/s, {r['votes']} votes")
    print(f"memory: peak {r['peak_mb_after_warm']:.0f} MB after the first {r['warm_frames']} frames, "
          f"{r['peak_mb_end']:.0f} MB after {r['frames']} (x{r['peak_growth']:.3f}); resident now {r['rss_mb_end']:.0f} MB")
    print("targets: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in r["targets"].items()))


def run_drive(args: argparse.Namespace) -> dict:
    """Run ``bench segment`` / ``bench map``; returns the result (printed by the caller or :func:`_print`)."""
    from ..benches.drive import bench_map, bench_segment
    from ..errors import fail

    if args.frames < 1 or args.warm < 1:
        raise fail("--frames and --warm must be >= 1", None, None, "--frames")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    run, m = _run_folder(args, work, bool(args.quick))
    if args.what == "segment":
        r = bench_segment(run, m, args.frames, args.exact_frames, args.stride, args.warm, args.distill_steps,
                          args.seed, work, getattr(args, "threads", None), getattr(args, "workers", None))
    else:
        r = bench_map(run, m, args.frames, args.warm, args.mode, args.cell, args.distill_steps, args.seed, work)
    return r


def print_drive(r: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(r, indent=1, default=float))
    else:
        _print(r)
