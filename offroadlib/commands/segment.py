"""``python -m offroadlib segment --model RUN --manifest M --out DIR [--frames SPEC] [--exact]``.

Applies a trained run folder (``RUN/model`` + ``RUN/clusters/centres.npz``) to every selected frame
of a manifest and writes, per frame, a palette label PNG, confidence / margin arrays and an overlay (JPEG, or PNG)
(:mod:`offroadlib.segment_drive`), plus an animated preview. Only images are needed (no
calibration, poses, LiDAR or masks). The fast path (default) runs the distilled dense student,
distilling it on the manifest's frames the first time the model meets this clip size and saving it
in the run folder (:func:`offroadlib.run_model.student_for`); ``--exact`` runs the exact sliding
window. Clip and stride scale with the manifest's image width. Rerunning resumes.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "run", "build_segmenter"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, metavar="RUN", help="run folder with model/ and clusters/centres.npz")
    p.add_argument("--manifest", required=True, help="manifest of the drive")
    p.add_argument("--out", required=True, help="output folder (labels/, scores/, overlay/, preview.gif)")
    p.add_argument("--frames", default=None, metavar="SPEC",
                   help="all (default), train, test, a slice of the frame order (0:100, ::10) or frame ids a,b,c")
    p.add_argument("--exact", action="store_true", help="exact sliding window (slow) instead of the dense student")
    p.add_argument("--stride", type=int, default=None, help="block size in px (default 3 px per 640 px of width)")
    p.add_argument("--roi", choices=("bottom_half", "full"), default="bottom_half", help="region segmented")
    p.add_argument("--distill-steps", type=int, default=300, help="steps when the student must be distilled")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--overlay", choices=("jpg", "png"), default="jpg", help="overlay file format (default jpg: 20x faster)")
    p.add_argument("--no-preview", action="store_true", help="skip the animated preview")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_segmenter(run, m, frames, exact: bool, stride, roi: str, distill_steps: int, seed: int,
                    progress: bool = True):
    """``(segment_fn(image) -> Segmentation, settings dict)`` for a loaded run on manifest ``m``."""
    from ..dense import exact_embed_fn, segment_fast
    from ..errors import fail
    from ..io import sha256_file
    from ..run_model import default_stride
    from ..segment import segment_exact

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
    from ..run_model import student_for

    pool = [f for f in m.frames if f.split != "test"]
    src = m if pool else m.model_copy(update={"frames": [f.model_copy(update={"split": None}) for f in m.frames]})
    if not pool:
        src._path = m._path
        print("note: every frame is a test frame; the student learns the teacher's embeddings on them "
              "(no label is used)", file=sys.stderr)
    student, folder, _ = student_for(run, src, width, steps=distill_steps, seed=seed, progress=progress)
    settings["student"] = sha256_file(folder / "student.safetensors")
    return (lambda img: segment_fast(student, img, centres, roi=roi, stride=stride, fg_size=window)), settings


def run(args: argparse.Namespace) -> int:
    import torch

    from ..manifest import load_manifest
    from ..run_model import load_run
    from ..colors import cluster_palette
    from ..segment_drive import segment_drive, select_frames

    if args.threads:
        torch.set_num_threads(int(args.threads))
    m = load_manifest(args.manifest)
    frames = select_frames(m, args.frames)
    run_ = load_run(args.model)
    fn, settings = build_segmenter(run_, m, frames, args.exact, args.stride, args.roi, args.distill_steps, args.seed,
                                   progress=not args.no_progress)
    r = segment_drive(m, frames, args.out, fn, settings, cluster_palette(run_.k), progress=not args.no_progress,
                      preview=not args.no_preview, overlay=args.overlay)
    rate = f"{r.fps:.1f} frames/s" if r.done else "nothing to do"
    print(f"segmented {r.done} frame(s) of {len(frames)} ({r.skipped} already done) with the "
          f"{settings['path']} path, stride {settings['stride']} px, clip {settings['window']} px, K = {settings['k']}: "
          f"{rate}")
    print(f"wrote {r.out}: labels/ (palette PNG, 255 = not segmented), scores/ (confidence, margin), overlay/"
          + (f", {r.preview.name}" if r.preview else "") + ", segmentation.json")
    return 0
