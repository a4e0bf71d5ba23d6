"""``python -m offroadlib segment --model RUN --manifest M --out DIR [--frames SPEC] [--exact]``.

Applies a trained run folder (``RUN/model`` + ``RUN/clusters/centres.npz``) to every selected frame
of a manifest and writes, per frame, a palette label PNG, confidence / margin arrays and an overlay (JPEG, or PNG)
(:mod:`offroadlib.inference.segment_drive`), plus an animated preview. Only images are needed (no
calibration, poses, LiDAR or masks). The fast path (default) runs the distilled dense student,
distilling it on the manifest's frames the first time the model meets this clip size and saving it
in the run folder (:func:`offroadlib.inference.run_model.student_for`); ``--exact`` runs the exact sliding
window. Clip and stride scale with the manifest's image width. Rerunning resumes.
"""
from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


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
    p.add_argument("--workers", type=int, default=None,
                   help="frames segmented side by side (default: the cores, at most 4; 1 with --exact or CUDA)")
    p.add_argument("--threads", type=int, default=None, help="torch threads while streaming (default: cores / workers)")
    p.add_argument("--overlay", choices=("jpg", "png"), default="jpg", help="overlay file format (default jpg: 20x faster)")
    p.add_argument("--no-preview", action="store_true", help="skip the animated preview")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..data.manifest import load_manifest
    from ..device import configure_streaming
    from ..inference.run_model import build_segmenter, load_run
    from ..colors import cluster_palette
    from ..inference.segment_drive import segment_drive, select_frames

    m = load_manifest(args.manifest)
    frames = select_frames(m, args.frames)
    run_ = load_run(args.model)
    fn, settings = build_segmenter(run_, m, frames, args.exact, args.stride, args.roi, args.distill_steps, args.seed,
                                   progress=not args.no_progress)
    with configure_streaming(args.threads, args.workers, args.exact) as proc:  # after any distillation (every core)
        r = segment_drive(m, frames, args.out, fn, settings, cluster_palette(run_.k), progress=not args.no_progress,
                          preview=not args.no_preview, overlay=args.overlay, workers=proc["workers"])
    rate = f"{r.fps:.1f} frames/s" if r.done else "nothing to do"
    print(f"segmented {r.done} frame(s) of {len(frames)} ({r.skipped} already done) with the "
          f"{settings['path']} path, stride {settings['stride']} px, clip {settings['window']} px, K = {settings['k']}: "
          f"{rate}")
    print(f"wrote {r.out}: labels/ (palette PNG, 255 = not segmented), scores/ (confidence, margin), overlay/"
          + (f", {r.preview.name}" if r.preview else "") + ", segmentation.json")
    return 0
