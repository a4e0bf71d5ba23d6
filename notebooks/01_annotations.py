# %% [markdown]
# # 01 Annotations: frames, anchors, and how training samples are built
#
# The method learns from **anchors**: image boxes on a few training frames, each with a label id that
# only means "same" or "different" *within its frame* (paper III-A). This notebook shows the anchors,
# counts them, and illustrates the sampling and the foreground/background composition of paper Fig. 3.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml", "data/B/manifest.yaml", "data/C/manifest.yaml"]
seed = 0
variant = "BG256"
fg_size_1920 = 96
input_size = 64
n_neg = 16

# %%
import numpy as np

from offroadlib import plots
from offroadlib.study import pipeline, present, write_metrics

subsets = pipeline.load_manifests(manifests, log=print)  # prints the split of each manifest
main = subsets[0]
cfg = pipeline.train_config(variant, main.calibration.width, fg_size_1920, input_size, n_neg,
                            batch_size=1, steps=1, lr=1e-3, tau=0.07, dim=8, seed=seed)

# %% [markdown]
# ## The data
# Frames per subset; *train* frames carry the training anchors, *val* frames (another drive) the
# anchors every choice reads, *test* frames the anchors scored once: `new_drive` frames lie on a drive
# without training frames (another place), `same_drive` frames on the training drive (metres from a
# training frame). Ground-truth masks are used only for evaluation.

# %%
summary = pipeline.annotation_summary(subsets)
present.table(summary, index="subset", digits=1, caption="Frames and training anchors per subset")

# %% [markdown]
# ## Anchors on training frames
# Box colours are the per-frame label ids (the same colour on two frames means nothing).

# %%
train_frames = main.frames_with_anchors("train")[:6]
fig = plots.anchors_figure([main.load_image(f) for f in train_frames], [f.anchor_boxes() for f in train_frames],
                           [f.anchor_labels() for f in train_frames],
                           [f"frame {f.id}: {len(f.anchor_labels())} anchors" for f in train_frames])
present.figure(fig, run_dir, "01_anchors", "Each box is one anchor; boxes of one colour on one frame share a "
               "label. Look for anchors on every kind of ground the frame shows, not only on the road.")

# %% [markdown]
# ## Labels per frame
# How many anchors each training frame carries, split by label id: every frame needs at least two
# labels, or it provides no negatives.

# %%
counts = [dict(zip(*np.unique(f.anchor_labels(), return_counts=True))) for f in main.frames_with_anchors("train")]
fig = plots.label_counts_figure([{int(k): int(v) for k, v in c.items()} for c in counts],
                                [f.id for f in main.frames_with_anchors("train")])
present.figure(fig, None, None, "Anchors per label id on each training frame. A frame with a single label "
               "would give no negatives; bars of very different heights mean some terrain is sampled more often.")

# %% [markdown]
# ## Sampling and composition (paper Fig. 3)
# A query anchor, a positive clipped near another anchor of the same label, and negatives clipped
# near anchors of other labels. Each sample is the foreground clip (solid) plus a larger background
# window around it (dashed), both resized to the encoder input and stacked on channels.

# %%
draw = pipeline.sample_composition(main, cfg, seed=seed, n_neg=4)
fig = plots.composition_figure(draw["image"], draw["centers"], draw["roles"], draw["fg_size"], draw["bg_size"])
present.figure(fig, run_dir, "01_composition", f"Query, positive and negatives on one frame: solid boxes are the "
               f"{draw['fg_size']:.0f} px clips, dashed boxes their {draw['bg_size']:.0f} px backgrounds. The "
               f"background overlaps neighbouring terrain: that context is what the BG variants add.")

# %% [markdown]
# ## Augmentation
# One draw of flip / greyscale / colour jitter per sample, applied identically to its foreground
# (left half) and background (right half), so the two stay consistent.

# %%
fig = plots.patches_figure(np.stack([draw["samples"], draw["augmented"]]), ["composed", "augmented"],
                           draw["roles"])
present.figure(fig, None, None, "Top: each sample as composed (foreground | background); bottom: after one "
               "augmentation draw. Both halves of a sample change the same way (same flip, same colour shift).")
present.table([{"sample": r, **{k: np.round(np.asarray(v[i], float), 2).tolist() for k, v in draw["params"].items()}}
               for i, r in enumerate(draw["roles"])], caption="The augmentation drawn for each sample", digits=2)

# %%
m0 = summary[pipeline.subset_name(main)]
write_metrics(run_dir, "01_annotations", dict(m0, subsets=summary, fg_size_px=cfg.fg_size,
                                              bg_size_px=draw["bg_size"]));

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `variant=BG320`: the dashed background boxes grow from 4 to 5 times the clip (BG192: 3 times).
# - `fg_size_1920=64`: the paper's clip size at 1920 px; clips shrink by a third and hold less texture.
# - `seed=1`: another draw of query, positive, negatives and augmentation; the anchors stay the same.
