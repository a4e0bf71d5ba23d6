"""Validation-only, label-free choice: how closely the distilled student (the fast path) follows the exact path.

For each seed's recipe run folder, the YCOR validation frames are segmented once by the exact sliding window
(the teacher, both views) and then, for each row, by a student distilled with the row's settings on the training
frames (test and validation frames excluded, as ``segment`` does). Printed per (seed, row), one JSON line:
the pooled pixel agreement of the two paths (no label needed) and, beside it, the Hungarian mIoU of each path
against the validation masks. Test frames are never read.

    PYTHONPATH=. .venv/bin/python docs/experiments/distill_rows.py runs/fresh/runs runs/fresh/data \\
        --seeds 0 1 2 --rows default steps1000 wide frames72 > rows.jsonl
    PYTHONPATH=. .venv/bin/python docs/experiments/distill_rows.py --table rows.jsonl
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROWS = {  # name: DistillConfig overrides (the default: 300 steps, widths 16-96, 32 frames, 1024 targets a frame)
    "default": {},
    "steps1000": {"steps": 1000},
    "wide": {"widths": (32, 64, 128, 192)},
    "frames72": {"max_frames": 72},
}


def run_rows(runs: Path, data: Path, seeds: list[int], rows: list[str], n_frames: int) -> None:
    import torch

    from offroadlib.data.manifest import load_manifest
    from offroadlib.evaluation.pixel_eval import pixel_scores
    from offroadlib.inference.dense import segment_fast
    from offroadlib.inference.distill import DistillConfig, train_student
    from offroadlib.inference.exact import exact_embed_fn
    from offroadlib.inference.run_model import default_stride, load_run
    from offroadlib.inference.segment import label_agreement, segment_exact

    torch.set_num_threads(2)
    m = load_manifest(data / "grouped" / "ycor" / "manifest.yaml")
    val = [f for f in m.frames if f.split == "val"][:n_frames]
    images, masks = [m.load_image(f) for f in val], [m.load_mask(f) for f in val]  # read once, used by every row
    width = m.calibration.width
    stride = default_stride(width)
    for seed in seeds:
        run = load_run(runs / f"ycor_default_s{seed}")
        cfg = run.config_for(width)
        window = int(round(cfg.fg_size))
        fn = exact_embed_fn(run.model, cfg)
        t0 = time.perf_counter()
        exact = [segment_exact(fn, im, run.centres, stride=stride, fg_size=window, batch=4096) for im in images]
        exact_s = (time.perf_counter() - t0) / len(val)
        ex = pixel_scores(exact, masks, m.ignore_ids, n_pred=len(run.centres))
        for name in rows:
            res = train_student(run.model, m, DistillConfig(seed=0, **ROWS[name]), None, teacher_cfg=cfg,
                                centres=run.centres, progress=False)
            t1 = time.perf_counter()
            fast = [segment_fast(res.student, im, run.centres, stride=stride, fg_size=window) for im in images]
            fast_s = (time.perf_counter() - t1) / len(val)
            fs = pixel_scores(fast, masks, m.ignore_ids, n_pred=len(run.centres))
            print(json.dumps({"seed": seed, "row": name, "sets": ROWS[name], "frames": len(val),
                              "agreement": label_agreement(exact, fast),
                              "per_frame_agreement": [label_agreement([e], [s]) for e, s in zip(exact, fast)],
                              "exact_miou": ex["miou"], "fast_miou": fs["miou"],
                              "exact_pixel_accuracy": ex["pixel_accuracy"], "fast_pixel_accuracy": fs["pixel_accuracy"],
                              "train_agreement_last": res.history[-1]["agreement"],
                              "distill_s": res.log["teacher_targets_s"] + res.log["train_s"],
                              "exact_s_per_frame": exact_s, "fast_s_per_frame": fast_s}, default=list), flush=True)


def table(path: Path) -> None:
    by = defaultdict(dict)
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            by[r["row"]][r["seed"]] = r
    base = by.get("default", {})
    print("| row | agreement, mean [min, max] | paired gain over default, min | fast mIoU | exact mIoU | distil s |")
    print("|---|---|---|---|---|---|")
    for name, rs in by.items():
        a = np.array([r["agreement"] for r in rs.values()])
        gains = [rs[s]["agreement"] - base[s]["agreement"] for s in rs if s in base]
        gain = f"{min(gains):+.3f}" if gains and name != "default" else "-"
        fm = np.mean([r["fast_miou"] for r in rs.values()])
        em = np.mean([r["exact_miou"] for r in rs.values()])
        ds = [r["distill_s"] for r in rs.values()]
        print(f"| {name} | {a.mean():.3f} [{a.min():.3f}, {a.max():.3f}] | {gain} | {fm:.3f} | {em:.3f} | "
              f"{min(ds):.0f}-{max(ds):.0f} |")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="?")
    p.add_argument("data", nargs="?")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    p.add_argument("--frames", type=int, default=24, help="validation frames scored (manifest order)")
    p.add_argument("--table", type=Path)
    a = p.parse_args(argv)
    if a.table:
        return table(a.table)
    if not (a.runs and a.data):
        sys.exit("need RUNS and DATA (or --table ROWS)")
    run_rows(Path(a.runs), Path(a.data), a.seeds, a.rows, a.frames)


if __name__ == "__main__":
    main()
