"""Validation-only: test-time views of the whole-frame network, and the pair's weight, on already trained pairs.

No training. Each seed's pair model (the window recipe with its ``frame_net``, ``real_recipe.py row`` runs) is
loaded; its window embedding is computed once per anchor and kept; its frame network's features are taken in other
ways (below); the pair is formed, K-means (K = 6) fitted on the YCOR training anchors, and the mean per-frame anchor
ARI scored on YCOR's validation groups and RUGD's validation sequences, as every recipe row is. Test frames are never
read. One JSON line per (seed, variant) in ``OUT/<variant>.jsonl``, in `real_recipe.py row`'s shape, so that
``confirm_row.py`` and ``recipe_table.py`` read them.

    PYTHONPATH=. .venv/bin/python docs/experiments/frame_tta.py RUNS DATA OUT [SEED ...]
    PYTHONPATH=. .venv/bin/python docs/experiments/frame_tta.py --table OUT

RUNS: a folder of ``ycor_default_s<N>/model`` pair models (``runs/libpair/runs``); DATA: their prepared data
(``runs/libpair/data``: ``grouped/ycor``, ``grouped/rugd``). ``--variants A B`` runs only those.

Why (nineteenth session). Test-time clip views lifted the window encoder by +0.05 (``view_scales.py``), and
multi-scale and mirrored inference is the usual test-time help of fully convolutional segmentation networks; the
whole-frame network is read at one width (512 px) only. And the pair weighs its two halves equally by
construction, never by a measurement.

Variants (declared in this file's commit, before any of them was read):
- ``pair``: the pair as the library forms it (frame map at 512 px); must reproduce the ``pair_library_rows_18``
  ARIs of the same seeds to the last digits (a check of this script).
- ``flip``: the frame map's features averaged with those of the mirrored frame (read at the mirrored points).
- ``w512_768``, ``w384_512``, ``w384_512_768``: features averaged over the frame resized to these widths.
- ``flip_w512_768``: both.
- ``fw0.35``, ``fw0.65``: the pair's cosine as ``(1 - w) cos_window + w cos_frame`` (halves scaled by
  sqrt(1 - w), sqrt(w)), w = 0.35 and 0.65 (the library: 0.5).

Read: no variant was a candidate. ``fw0.35`` gained +0.018, +0.018, +0.016 (mean +0.017, under +0.02); mirroring
and widths did not gain (means -0.022 to -0.002). Declared then, before they ran: ``fw0.25`` and ``fw0.2``, the same
rule, the same seeds 0-2 (so the weight has now been read at five values on them: what passes must still pass on
seeds 3-8).

Twentieth session (declared in the commit that added them, before either was read), on the bf16 default's models
(``runs/fbf16/runs``, ``--prefix ycor_frame_bf16-True``), whose ``pair`` must reproduce ``frame_bf16_rows_19.jsonl``:
- ``region``: each point's frame feature replaced by the mean feature (unit) of its Felzenszwalb region (scale 100,
  sigma 0.8, at the network's 512 px input, the map read bilinearly at every input pixel).
- ``region_half``: the mean of the point's unit feature and its region's (renormalised).
Why: a label-free way to keep one surface's points together; ``frame_region_points`` trains on the same regions.

Twentieth session, declared in a later commit (before either was read; the two above had not been read either):
BatchNorm statistics of the frame network re-estimated on unlabelled whole frames (AdaBN, Li et al. 2016; the
thirteenth session's ``bn_adapt.py`` did it for the windows, not for this network). The network's running statistics
are those of its last training steps: crops of the 12 annotated frames. Each variant passes whole frames (at 512 px,
as read) through a copy in training mode, cumulative averages (momentum None), no gradients, no labels:
- ``bn_drive``: the statistics of all 72 YCOR training frames (labelled or not), for every split.
- ``bn_target``: ``bn_drive`` for the training anchors and the centres; each scored split's own frames (YCOR's
  validation groups, RUGD's validation sequences; the drive being segmented, images only) for its anchors.
The window half is the library's. Same rule as the two above.

Read (twentieth session): no candidate; ``region_half`` gained on every seed, +0.017 on average (under +0.02).
Declared after that read, before any of its seeds 3-8 was trained: ``region_half`` on the fresh seeds 3-8 under the
confirmation rule (``confirm_row.py OUT/region_half.jsonl OUT/pair.jsonl 3 4 5 6 7 8``: mean paired difference
>= 0.02 and its 95 % bootstrap interval above 0). Chosen after its screen, so only seeds 3-8 count; it is the only
variant taken there (the frame weight 0.35 came as close, but its neighbours 0.25 and 0.2 showed no trend).

Rule (declared with the variants). Screening on seeds 0-2 (already read for ``pair``): a variant is a candidate
when its mean paired gain over ``pair`` (mean of the two validation ARIs, per seed) is at least +0.02 and each of the
three seeds gains. The candidate with the largest mean gain (none: the library stays) is then run on the fresh
seeds 3-8 (``runs/libpair38/runs``), and passes if ``confirm_row.py`` says so against ``pair`` on those seeds (mean
paired difference >= 0.02, 95 % bootstrap interval above 0). Only a variant that passes goes into the library.
"""
from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

VARIANTS = {  # name: (frame widths, mirrored too, frame weight)
    "pair": ((512,), False, 0.5),
    "flip": ((512,), True, 0.5),
    "w512_768": ((512, 768), False, 0.5),
    "w384_512": ((384, 512), False, 0.5),
    "w384_512_768": ((384, 512, 768), False, 0.5),
    "flip_w512_768": ((512, 768), True, 0.5),
    "fw0.35": ((512,), False, 0.35),
    "fw0.65": ((512,), False, 0.65),
    "fw0.25": ((512,), False, 0.25),  # declared after the rows above were read (below)
    "fw0.2": ((512,), False, 0.2),
    "region": ((512,), False, 0.5),  # twentieth session: region pooling (RegionViews)
    "region_half": ((512,), False, 0.5),
    "bn_drive": ((512,), False, 0.5),  # twentieth session: AdaBN of the frame network (bn_estimate)
    "bn_target": ((512,), False, 0.5),
}
REGION = {"region": 1.0, "region_half": 0.5}  # the region mean's share of a point's frame feature
BN = {"bn_drive", "bn_target"}  # BatchNorm statistics re-estimated (bn_estimate)


class Cached:
    """An embed function whose outputs are kept per (image, centres): the window part is computed once."""

    def __init__(self, fn):
        self.fn, self.fg_size, self.memo = fn, fn.fg_size, {}

    def __call__(self, image, centers):
        from offroadlib.method.patches import image_key

        key = (image_key(image), np.asarray(centers, np.float32).tobytes())
        if key not in self.memo:
            self.memo[key] = self.fn(image, centers)
        return self.memo[key]


class FrameViews:
    """The frame network's unit features at points, averaged over widths (and the mirrored frame), renormalised."""

    def __init__(self, net, widths, flip):
        self.net, self.widths, self.flip = net.eval(), widths, flip

    @torch.no_grad()
    def __call__(self, image, centers):
        from offroadlib.method.frame_net import frame_input, sample_points

        c = np.asarray(centers, np.float32).reshape(-1, 2)
        z = 0
        for w in self.widths:
            for mirror in ((False, True) if self.flip else (False,)):
                img = np.ascontiguousarray(image[:, ::-1]) if mirror else image
                x = frame_input(img, w)
                s = x.shape[-1] / image.shape[1]
                p = torch.as_tensor(c * s)
                if mirror:
                    p[:, 0] = x.shape[-1] - p[:, 0]
                z = z + sample_points(self.net(x).float(), p, x.shape[-2:]).numpy()
        return z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)


class RegionViews:
    """The frame network's unit feature at a point blended with the mean unit feature of its Felzenszwalb region:
    ``(1 - share) point + share region``, renormalised (one map and one segmentation per image, kept)."""

    def __init__(self, net, share):
        self.net, self.share, self.key, self.cache = net.eval(), share, None, None

    @torch.no_grad()
    def __call__(self, image, centers):
        import torch.nn.functional as F

        from offroadlib.inference.refine import superpixels
        from offroadlib.method.frame_net import frame_input, sample_points
        from offroadlib.method.patches import image_key

        x = frame_input(image, self.net.cfg.work_width)
        h, w = x.shape[-2:]
        if self.key != image_key(image):
            fmap = self.net(x).float()
            dense = F.normalize(F.interpolate(fmap, size=(h, w), mode="bilinear", align_corners=False)[0], dim=0)
            rgb = (x[0].permute(1, 2, 0).clamp(0, 1) * 255).round().to(torch.uint8).numpy()
            seg = torch.as_tensor(superpixels(rgb, "felzenszwalb", scale=100.0)).reshape(-1)
            sums = torch.zeros(int(seg.max()) + 1, dense.shape[0]).index_add_(0, seg, dense.reshape(len(dense), -1).T)
            self.key, self.cache = image_key(image), (fmap, seg, F.normalize(sums, dim=1))
        fmap, seg, means = self.cache
        c = torch.as_tensor(np.asarray(centers, np.float32).reshape(-1, 2) * (w / image.shape[1]))
        z = sample_points(fmap, c, (h, w))
        cx, cy = c[:, 0].long().clamp(0, w - 1), c[:, 1].long().clamp(0, h - 1)
        z = F.normalize((1 - self.share) * z + self.share * means[seg[cy * w + cx]], dim=1)
        return z.numpy()


@torch.no_grad()
def bn_estimate(net, images):
    """A copy of ``net`` whose BatchNorm statistics are the cumulative average over ``images`` (whole frames)."""
    import copy

    from offroadlib.method.frame_net import frame_input

    m = copy.deepcopy(net).eval()
    for b in m.modules():
        if isinstance(b, torch.nn.modules.batchnorm._BatchNorm):
            b.reset_running_stats()
            b.momentum = None
            b.train()
    for im in images:
        m(frame_input(im, m.cfg.work_width))
    return m.eval()


class Pair:
    def __init__(self, window, frame, weight):
        self.window, self.frame, self.weight, self.fg_size = window, frame, weight, window.fg_size

    def __call__(self, image, centers):
        from offroadlib.method.frame_net import pair

        z = pair(self.window(image, centers), self.frame(image, centers))
        if self.weight == 0.5:
            return z  # the library's pair, to the last digit
        z = z * math.sqrt(2.0)
        d = z.shape[1] - self.frame.net.dim
        z[:, :d] *= math.sqrt(1 - self.weight)
        z[:, d:] *= math.sqrt(self.weight)
        return z.astype(np.float32)


def window_halves(model, cfg, ycor, rugd):
    """The window half of a pair model for each dataset (its frame network left out), computed once per anchor."""
    from offroadlib.evaluation.evaluate import embed_at_width
    from offroadlib.method.embed import EncoderEmbed

    windows = {}
    for name, m in (("ycor", ycor), ("rugd", rugd)):
        fn = embed_at_width(EncoderEmbed(model, cfg), m.calibration.width, ycor.calibration.width)
        fn.frame = None  # the window half alone; the frame half is formed by the caller
        windows[name] = Cached(fn)
    return windows


def score_row(fns, fit, ycor, rugd, seed, variant, out, **extra):
    """K-means (K = 6) on ``fit``'s YCOR training anchors; ``fns[name]``'s validation anchors scored; one JSON line
    in ``out / <variant>.jsonl`` (``real_recipe.py row``'s shape, ``extra`` keys added)."""
    from offroadlib.evaluation.evaluate import anchor_scores
    from offroadlib.method.embed import embed_anchors, train_centres

    centres, _ = train_centres(fit, ycor, 6, seed)
    sc = {}
    for name, m in (("ycor", ycor), ("rugd", rugd)):
        s = anchor_scores(embed_anchors(fns[name], m, "val"), centres)
        sc[name] = {"accuracy": s["accuracy"], "ari": s["ari"], "n_frames": s["n_frames"]}
    line = {"data": "ycor", "split": "val", "seed": seed, "variant": variant, **extra, "scores": {"ours": sc}}
    print(json.dumps(line), flush=True)
    with open(out / f"{variant}.jsonl", "a") as f:
        f.write(json.dumps(line) + "\n")
    return line


def rows(runs: Path, data: Path, out: Path, seeds, variants=None, prefix: str = "ycor_default") -> None:
    from offroadlib.data.manifest import load_manifest
    from offroadlib.method.checkpoint import load_model
    from offroadlib.method.frame_net import frame_of

    ycor, rugd = (load_manifest(data / "grouped" / n / "manifest.yaml") for n in ("ycor", "rugd"))
    out.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        model, cfg = load_model(runs / f"{prefix}_s{seed}" / "model")
        net = frame_of(model)
        if variants is None or BN & set(variants):
            drive = bn_estimate(net, [ycor.load_image(f) for f in ycor.frames if f.split == "train"])
            target = {n: bn_estimate(net, [m.load_image(f) for f in m.frames if f.split == "val"])
                      for n, m in (("ycor", ycor), ("rugd", rugd))}
        windows = window_halves(model, cfg, ycor, rugd)
        for variant, (widths, flip, weight) in VARIANTS.items():
            if variants and variant not in variants:
                continue
            # the frame network each part reads: "train" fits the centres, "ycor" / "rugd" score their anchors
            nets = {"bn_drive": {"train": drive, "ycor": drive, "rugd": drive},
                    "bn_target": {"train": drive, **target}}.get(variant) if variant in BN else {}
            views = (lambda k: RegionViews(net, REGION[variant])) if variant in REGION else \
                (lambda k: FrameViews(nets.get(k, net), widths, flip))
            fns = {k: Pair(w, views(k), weight) for k, w in windows.items()}
            score_row(fns, Pair(windows["ycor"], views("train"), weight), ycor, rugd, seed, variant, out)


def table(out: Path) -> None:
    per = {}
    for p in sorted(out.glob("*.jsonl")):
        d = {}
        for line in open(p):
            r = json.loads(line)
            s = r["scores"]["ours"]
            d[r["seed"]] = (s["ycor"]["ari"], s["rugd"]["ari"])
        per[p.stem] = d
    base = per.get("pair", {})
    print("| variant | seeds | YCOR val ARI | RUGD val ARI | mean | paired gain over pair, per seed | candidate |")
    print("|---|---|---|---|---|---|---|")
    for name in VARIANTS:
        d = per.get(name)
        if not d:
            continue
        seeds = sorted(d)
        y, r = [d[s][0] for s in seeds], [d[s][1] for s in seeds]
        gains = [np.mean(d[s]) - np.mean(base[s]) for s in seeds if s in base]
        ok = len(gains) == len(seeds) and np.mean(gains) >= 0.02 and min(gains) > 0
        rng = lambda v: f"{np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]"  # noqa: E731
        print(f"| {name} | {', '.join(map(str, seeds))} | {rng(y)} | {rng(r)} | {np.mean([y, r]):.3f} | "
              f"{', '.join(f'{g:+.3f}' for g in gains)} (mean {np.mean(gains):+.3f}) | "
              f"{'yes' if ok and name != 'pair' else 'no'} |")


if __name__ == "__main__":
    if sys.argv[1] == "--table":
        table(Path(sys.argv[2]))
    else:
        args = sys.argv[1:]
        prefix = "ycor_default"
        if "--prefix" in args:
            i = args.index("--prefix")
            prefix, args = args[i + 1], args[:i] + args[i + 2:]
        only = args[args.index("--variants") + 1:] if "--variants" in args else None
        args = args[:args.index("--variants")] if only else args
        rows(Path(args[0]), Path(args[1]), Path(args[2]), [int(s) for s in args[3:]] or [0, 1, 2], only, prefix)
