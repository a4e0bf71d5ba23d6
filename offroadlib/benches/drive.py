"""``bench segment`` and ``bench map``: the own-drive commands' rates and memory over a long drive.

A long drive is the manifest's frames cycled up to ``n_frames`` (:func:`cycled_manifest`: new frame
ids, the same files), streamed through exactly what the commands run
(:func:`offroadlib.inference.segment_drive.segment_drive`, :func:`offroadlib.mapping.drive_map.map_drive`), into a
scratch folder that is removed afterwards. Memory is the process's resident set: its peak
(``ru_maxrss``) after the first ``warm`` frames and at the end, and their ratio (target <= 1.10:
streaming holds no frame it is done with). ``bench segment`` also times the exact sliding window
on ``exact_frames`` frames in the same process (same frames, same writes), so the fast / exact
ratio is measured, not assumed.
"""
from __future__ import annotations

import resource
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

__all__ = ["rss_mb", "peak_mb", "cycled_manifest", "bench_segment", "bench_map"]


def rss_mb() -> float:
    """Current resident set size of this process (MB, from ``/proc/self/statm``; peak where unavailable)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    except (OSError, ValueError, IndexError):
        return peak_mb()


def peak_mb() -> float:
    """Peak resident set size of this process so far (MB; Linux reports ``ru_maxrss`` in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cycled_manifest(m, n_frames: int):
    """A copy of manifest ``m`` whose frames are ``m``'s cycled to ``n_frames`` (ids ``c000123``; the same
    images, scans and poses; anchors dropped). It keeps ``m``'s folder, so its paths resolve."""
    frames = [m.frames[i % len(m.frames)].model_copy(update={"id": f"c{i:06d}", "anchors": []})
              for i in range(int(n_frames))]
    out = m.model_copy(update={"frames": frames})
    out._path = m._path
    return out


class _Memory:
    def __init__(self, warm: int) -> None:
        self.warm, self.at_warm, self.rss_at_warm = int(warm), None, None

    def __call__(self, done: int) -> None:
        if done == self.warm:
            self.at_warm, self.rss_at_warm = peak_mb(), rss_mb()

    def report(self, start: float) -> dict[str, Any]:
        end = peak_mb()
        return {"peak_mb_start": start, "peak_mb_after_warm": self.at_warm, "peak_mb_end": end,
                "rss_mb_after_warm": self.rss_at_warm, "rss_mb_end": rss_mb(), "warm_frames": self.warm,
                "peak_growth": (end / self.at_warm) if self.at_warm else None}


def bench_segment(run, m, n_frames: int = 5000, exact_frames: int = 3, stride: Optional[int] = None,
                  warm: int = 100, distill_steps: int = 300, seed: int = 0, work: Optional[Path] = None,
                  threads: Optional[int] = None, workers: Optional[int] = None) -> dict:
    """Fast path over ``n_frames`` cycled frames (rate, memory) and the exact path on ``exact_frames``, both
    under the ``segment`` command's process settings (:func:`offroadlib.device.configure_streaming`)."""
    from ..device import configure_streaming
    from ..inference.run_model import build_segmenter
    from ..colors import cluster_palette
    from ..inference.segment_drive import segment_drive

    pal = cluster_palette(run.k)
    fast_fn, settings = build_segmenter(run, m, m.frames, False, stride, "bottom_half", distill_steps, seed,
                                        progress=False)
    exact_fn, esettings = build_segmenter(run, m, m.frames, True, stride, "bottom_half", distill_steps, seed)
    scratch = Path(tempfile.mkdtemp(prefix="bench-segment-", dir=work))
    try:
        img = m.load_image(m.frames[0])
        with configure_streaming(threads, workers) as process:
            for _ in range(3):  # warm-up: trace, freeze, let oneDNN fuse
                fast_fn(img)
            long = cycled_manifest(m, n_frames)
            mem = _Memory(min(warm, n_frames))
            start = peak_mb()
            r = segment_drive(long, long.frames, scratch / "fast", fast_fn, settings, pal, progress=False,
                              preview=False, on_frame=mem, workers=process["workers"])
            memory = mem.report(start)  # before the exact path's big batches raise the peak
        with configure_streaming(threads, 1, exact=True) as eprocess:  # what `segment --exact` runs
            exact_fn(img)  # warm-up of the exact path
            short = cycled_manifest(m, max(1, exact_frames))
            e = segment_drive(short, short.frames, scratch / "exact", exact_fn, esettings, pal, progress=False,
                              preview=False)
        out = {"frames": r.done, "image_size": [m.calibration.width, m.calibration.height], "stride": settings["stride"],
               "window": settings["window"], "k": run.k, "roi": "bottom_half",
               "fast_fps": r.fps, "fast_model_fps": r.done * r.workers / r.model_seconds, "fast_s": r.seconds,
               "exact_frames": e.done, "exact_fps": e.fps, "exact_s_per_frame": e.seconds / e.done,
               "exact_model_s_per_frame": e.model_seconds / e.done, "ratio": r.fps / e.fps,
               "process": process, "exact_process": eprocess, **memory}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    out["targets"] = {"fast_fps>=20": out["fast_fps"] >= 20,
                      "peak_growth<=1.10": out["peak_growth"] is not None and out["peak_growth"] <= 1.10}
    return out


def bench_map(run, m, n_frames: int = 5000, warm: int = 100, mode: str = "flat", cell: float = 0.2,
              distill_steps: int = 300, seed: int = 0, work: Optional[Path] = None) -> dict:
    """``map`` over ``n_frames`` cycled frames of ``m`` (segmented once, fast path): rate and memory."""
    from ..inference.run_model import build_segmenter
    from ..mapping.drive_map import map_drive
    from ..colors import cluster_palette
    from ..inference.segment_drive import segment_drive

    scratch = Path(tempfile.mkdtemp(prefix="bench-map-", dir=work))
    try:
        fn, settings = build_segmenter(run, m, m.frames, False, None, "bottom_half", distill_steps, seed, progress=False)
        segment_drive(m, m.frames, scratch / "seg", fn, settings, cluster_palette(run.k), progress=False, preview=False)
        long = cycled_manifest(m, n_frames)
        for i, f in enumerate(long.frames):  # cycled frames read the labels of their source frame
            src = scratch / "seg" / "labels" / f"{m.frames[i % len(m.frames)].id}.png"
            dst = scratch / "seg" / "labels" / f"{f.id}.png"
            if not dst.exists():
                dst.hardlink_to(src)
        mem = _Memory(min(warm, n_frames))
        start = peak_mb()
        t0 = time.perf_counter()
        r = map_drive(long, scratch / "seg", scratch / "map", mode=mode, cell=cell, progress=False, on_frame=mem)
        secs = time.perf_counter() - t0
        out = {"frames": r.frames, "mode": mode, "cell": cell, "grid_shape": None, "map_fps": r.frames / secs,
               "seconds": secs, "votes": r.counts.get("accumulated", 0), **mem.report(start)}
        with np.load(scratch / "map" / "map.npz") as z:
            out["grid_shape"] = list(z["label"].shape)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    out["targets"] = {"peak_growth<=1.10": out["peak_growth"] is not None and out["peak_growth"] <= 1.10}
    return out
