"""``python -m offroadlib validate MANIFEST``: validate a manifest and print a summary."""
from __future__ import annotations

import argparse
from collections import Counter

from ..data.manifest import load_manifest


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("manifest", help="path to a manifest YAML")
    p.add_argument("--images", action="store_true", help="also decode every image and mask and check its size")


def summary(m) -> str:
    frames = m.frames
    ann = [f for f in frames if f.anchors]
    n_anchor = sum(len(f.anchors) for f in frames)
    labels = [len(set(a.label for a in f.anchors)) for f in ann]
    splits = Counter(f.split or "-" for f in frames)
    mods = {
        "pose": sum(f.pose is not None for f in frames),
        "lidar": sum(f.lidar is not None for f in frames),
        "lidar_labels": sum(f.lidar_labels is not None for f in frames),
        "mask": sum(f.mask is not None for f in frames),
        "depth": sum(f.depth is not None for f in frames),
    }
    w, h = m.calibration.image_size
    lines = [
        f"manifest   {m.path}",
        f"dataset    {m.dataset}" + (f" / subset {m.subset}" if m.subset else ""),
        f"image      {w}x{h}, intrinsics {'yes' if m.calibration.K else 'no'}, "
        f"distortion {(m.calibration.distortion_model or 'yes') if m.calibration.distortion else 'no'}",
        f"frames     {len(frames)} (" + ", ".join(f"{k}: {v}" for k, v in sorted(splits.items())) + ")",
        f"anchors    {n_anchor} on {len(ann)} frames"
        + (f", labels per frame min {min(labels)} / mean {sum(labels) / len(labels):.1f} / max {max(labels)}" if labels else ""),
        "modalities " + ", ".join(f"{k} {v}/{len(frames)}" for k, v in mods.items()),
        f"classes    {len(m.classes or [])}" + (" + ground-truth map" if m.ground_truth_map else ""),
    ]
    bad = m.unusable_frames()
    if bad:
        lines.append(f"warning    {len(bad)} annotated frame(s) carry a single label and are unusable for training: "
                     + ", ".join(f.id for f in bad[:10]) + (" ..." if len(bad) > 10 else ""))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    m = load_manifest(args.manifest)
    if args.images:
        for f in m.frames:
            m.load_image(f)
            if f.mask:
                m.load_mask(f)
    print(summary(m))
    return 0
