# %% [markdown]
# # 04 Segmentation of held-out frames
#
# A window slides over the bottom half of the image (paper III-C); each window is composed like a
# training sample, encoded, and labelled with its most similar centre (argmax cosine similarity; the
# paper's argmin is a typo). The label fills the stride x stride block at the window centre.
# The frames scored are test frames of a **new drive** (another world, never seen in training); the
# last section repeats the pixel scores for every training seed, subset and drive. The synthetic data
# has pixel ground truth, so we score clusters against classes after Hungarian matching (mIoU,
# accuracy) and with ARI / NMI, and compare two baselines through the same pipeline:
# the **same encoder with random weights**, and **hand-made** colour (Lab) and texture (LBP) features.
#
# Exact sliding windows cost one encoder pass per window. The fast path (issue 7) first **distils**
# the encoder into a fully convolutional student that embeds the whole region in one pass
# (`distill_steps`; 0 turns it off and the fast path is then the batched exact encoder); both paths
# segment the same frames here, so their agreement and their scores are measured, not assumed.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml"]
seed = 0
seeds = [0, 1, 2]
K = 6
stride = 6
segmentation_path = "fast"
distill_steps = 300
n_seg_frames = 6
superpixels = ""

# %%
import numpy as np

from offroadlib.evaluation import evaluate
from offroadlib import plots
from offroadlib.colors import cluster_palette, colorize
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import load_centres
from offroadlib.method.frame_net import frame_only
from offroadlib.inference.segment import label_agreement
from offroadlib.data.splits import drive_kind
from offroadlib.study import pipeline, present, seeds as seed_runs, RunDir, write_metrics

subsets = pipeline.load_manifests(manifests)
main = subsets[0]
model, cfg = load_model(RunDir(run_dir).model)
centres, _ = load_centres(RunDir(run_dir).centres)
frames = evaluate.eval_frames(main, n_seg_frames, "test", "new_drive") or evaluate.eval_frames(main, n_seg_frames)
drive = drive_kind(main, frames[0]) if frames else "none"
methods = {"ours": (evaluate.encoder_embed_fn(model, cfg), centres), **evaluate.fitted_baselines(cfg, main, K, seed)}

# %% [markdown]
# ## Distil the dense student
# Its training frames are the training drive's frames outside the test split (never a validation or
# test drive); no label is used.

# %%
student, distill_s = (pipeline.distil_student(model, cfg, main, centres, distill_steps, seed, RunDir(run_dir).student)
                      if segmentation_path == "fast" else (None, 0.0))
alone = frame_only(model)  # the frame network alone is the embedding: its map is read at every window, no student
present.note("Student: " + ("none needed: the whole-frame network alone is the embedding." if alone else
                             "none; the fast path is the batched exact encoder." if student is None else
                             f"{distill_steps} distillation steps in {distill_s:.0f} s."))

# %% [markdown]
# ## Segment
# Every method segments the same held-out frames with the same K, ROI and stride; ours also by the
# exact sliding window, the reference the fast path is compared with.

# %%
segs = {name: evaluate.segment_frames(fn, main, frames, c, stride, segmentation_path,
                                      student=student if name == "ours" else None) for name, (fn, c) in methods.items()}
exact = segs["ours"] if student is None and not alone else evaluate.segment_frames(methods["ours"][0], main, frames, centres, stride, "exact")
agreement = label_agreement(segs["ours"], exact)
pipeline.save_segmentations(RunDir(run_dir).segmentation, frames, segs["ours"])
present.table({**{name: {"s per frame": sum(x.seconds for x in s) / len(s), "windows per frame": s[0].n_windows}
                  for name, s in segs.items()},
                "ours, exact path": {"s per frame": float(np.mean([x.seconds for x in exact])),
                                     "windows per frame": exact[0].n_windows}},
              index="method", caption=f"Segmentation time on {len(frames)} {drive} frames")
present.note(f"Pixel labels of the fast path agree with the exact sliding window on {agreement:.1%} of the pixels.")

# %% [markdown]
# ## Segmentations in cluster colours, beside the ground truth
# Cluster colours are arbitrary (a cluster is not a class); the truth uses the class palette.

# %%
masks = evaluate.masks_of(main, frames)
pal, gt_pal = cluster_palette(K), main.class_colors()
rows = [[main.load_image(f)] + [colorize(segs[n][i].labels, pal) for n in methods]
        + [colorize(masks[i] if masks[i] is not None else np.full(segs["ours"][i].labels.shape, -1), gt_pal)]
        for i, f in enumerate(frames[:4])]
fig = plots.segmentation_figure(rows, ["image"] + list(methods) + ["ground truth"], [f.id for f in frames[:4]])
present.figure(fig, run_dir, "04_segmentations", "Held-out frames, bottom half segmented. Colours of a method "
               "are its clusters (arbitrary, not classes). Look for regions that follow the truth's borders "
               "(road edge, bushes), and compare with the random-init and hand-made columns.")

# %% [markdown]
# ## Pixel scores against the ground truth
# One Hungarian matching of clusters to classes over all scored pixels of all frames, then mIoU and
# pixel accuracy; ARI and NMI need no matching.

# %%
scores = {name: evaluate.pixel_scores(segs[name], masks, main.ignore_ids, n_pred=K, seed=seed) for name in methods}
exact_scores = evaluate.pixel_scores(exact, masks, main.ignore_ids, n_pred=K, seed=seed)
refined = {}
if superpixels:  # every superpixel takes the majority label of its pixels (offroadlib.inference.refine)
    from offroadlib.inference.refine import refine_segmentations

    images = [main.load_image(f) for f in frames]
    refined = {f"{name} + {superpixels}": evaluate.pixel_scores(refine_segmentations(images, segs[name], superpixels),
                                                                 masks, main.ignore_ids, n_pred=K, seed=seed)
               for name in methods}
present.table({**scores, "ours, exact path": exact_scores, **refined}, index="method",
              caption=f"Pixel scores on {len(frames)} {drive} test frames (0-1; mIoU and accuracy after Hungarian "
                      "matching)" + (f"; '+ {superpixels}': the same labels refined by {superpixels} superpixels "
                                     "(majority label per superpixel)" if superpixels else ""))
fig = plots.scores_figure(scores, f"{len(frames)} {drive} frames, K = {K}")
present.figure(fig, run_dir, "04_scores", "The same scores as bars: the gap between ours and the two baselines "
               "is what training on anchors buys; all three use the same K, window and stride.")

# %% [markdown]
# ## Over seeds, subsets and drives
# Every seed's model with its own centres (notebook 03) segments `n_seg_frames` test frames of each
# subset's new drive and of its training drive (same drive: near-duplicates of training frames), by the
# batched exact path (the same for every seed).

# %%
px = seed_runs.pixel_seeds(seed_runs.load_seed_models(run_dir, seeds), seed_runs.load_seed_centres(run_dir, seeds),
                           subsets, K, stride, n_seg_frames, seed)
present.table({f"{n}, {es}": {"mIoU": v["miou"]["mean"], "mIoU sd": v["miou"]["std"],
                              "accuracy": v["pixel_accuracy"]["mean"], "accuracy sd": v["pixel_accuracy"]["std"]}
               for n, d in px["subsets"].items() for es, v in d.items()}, index="subset, frames",
              caption=f"Pixel scores of every training seed ({list(seeds)}): mean and sd; new_drive: another world, "
                      "same_drive: frames of the training drive.")

# %%
write_metrics(run_dir, "04_segmentation", dict(
    scores["ours"], miou_random_init=scores["random_init"]["miou"], miou_handcrafted=scores["handcrafted"]["miou"],
    methods=scores, n_frames=len(frames), seconds_per_frame={n: float(np.mean([x.seconds for x in s])) for n, s in segs.items()},
    path="frame" if alone else "student" if student is not None else "batched_exact", distill_steps=distill_steps if student is not None else 0,
    distill_seconds=distill_s, exact=exact_scores, exact_seconds_per_frame=float(np.mean([x.seconds for x in exact])),
    fast_exact_agreement=agreement, frames_drive=drive, seeds=list(seeds), subsets=px["subsets"],
    **({"superpixels": superpixels, "miou_superpixel": refined[f"ours + {superpixels}"]["miou"],
        "superpixel_methods": {k.split(" + ")[0]: v for k, v in refined.items()}} if superpixels else {}),
    miou_new_drive=px["subsets"][pipeline.subset_name(main)]["new_drive"]["miou"]["mean"],
    miou_same_drive=px["subsets"][pipeline.subset_name(main)]["same_drive"]["miou"]["mean"]));

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `distill_steps=0`: no student; the fast path is then the batched exact encoder, slower but with
#   agreement 1.0 by construction.
# - `segmentation_path=exact`: the paper's one-window-per-block path everywhere (slow on a CPU).
# - `stride=3`: the paper's stride; finer label blocks, about four times the windows of stride 6 on the
#   exact path, and a small change of the scores.
# - `n_seg_frames=2`: fewer frames scored; the scores move more from run to run.
